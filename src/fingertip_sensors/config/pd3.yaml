# Calibration of the Nitta PD3-32-10-105 3-axis load cell above the fingertip, as read through
# its strain amplifier and a 16-bit A/D bridge that frames samples with the `dle` codec.
#
# The matrix, offsets and rated ranges below are NOMINAL placeholders for a fingertip test rig
# (full A/D scale = 1.25 x rated), not the data of a particular unit: replace them with the
# calibration sheet of your load cell and amplifier gain. Format: package README, "Calibration file".
sensor: Nitta PD3-32-10-105 3-axis load cell
channels: 3
# Channel order on the wire: Fx bridge, Fz bridge, My bridge.
outputs: [force.x, force.z, torque.y]
# SI per count (rows: outputs, columns: channels); the small off-diagonal terms are the cross-talk
# a calibration sheet typically lists, so the full-matrix path is exercised.
matrix:
  - [3.8147e-4, 2.0e-6, 0.0]
  - [-3.0e-6, 3.8147e-4, 0.0]
  - [0.0, 0.0, 1.1444e-5]
offset: [0, 0, 0]
rated: [10.0, 10.0, 0.3]       # |force.x| N, |force.z| N, |torque.y| N m
adc_range: [-32768, 32767]
