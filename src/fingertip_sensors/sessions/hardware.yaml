# Live hardware with the shipped configurations: the micro sensor on /dev/ttyACM0 (hexline,
# 921600 Bd) and the Nitta PD3 on /dev/ttyUSB0 (dle, 460800 Bd), both with the calibrations
# shipped in share/fingertip_sensors/config (nominal placeholders: replace them with your units'
# data). Your stage driver publishes fingertip/stage/position. Runs until Ctrl-C; records the
# session. Edit the ports (a udev symlink under /dev/serial/by-id survives replugging).
session: hardware
fingertip: paper
motion: stage
source:
  kind: hardware
  micro_sensor:
    port: /dev/ttyACM0
    codec: hexline
    baud_rate: 921600
  load_cell:
    port: /dev/ttyUSB0
    codec: dle
    baud_rate: 460800
outputs:
  detector: true
  model: true
  record: true
