# bags/paper replayed at real time into the detector and the model, watched live in Foxglove:
# connect the Foxglove app to ws://127.0.0.1:8765 and import layouts/fingertip.json
# (share/fingertip_sensors/layouts). The server listens on loopback only.
session: live_view_paper
fingertip: paper
motion: stage
source:
  kind: bag
  bag: bags/paper
  rate: 1.0
outputs:
  detector: true
  model: true
  live_view:
    host: 127.0.0.1
    port: 8765
