# The bundled bag bags/paper (bags/README.md) replayed through the model node (following the
# replayed stage, mu estimated from the load cell) and the slip detector (both sensors), at real
# time. Run it from the repository root: the bag path is relative to the working directory.
session: bag_paper
fingertip: paper
motion: stage
source:
  kind: bag
  bag: bags/paper
  rate: 1.0
outputs:
  detector: true
  model: true
