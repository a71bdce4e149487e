# Calibration of the 3-axis micro force sensor embedded at the centre of the fingertip's
# equatorial surface (base reaction of the centre cantilever), read as 24-bit ASCII-hex lines
# (`hexline` codec) with an on-chip temperature reading.
#
# Scales, offsets, rated ranges and drift terms are NOMINAL placeholders (full A/D scale =
# 1.25 x rated), not the data of a particular chip: replace them with your chip's calibration.
# Format: package README, "Calibration file".
sensor: 3-axis MEMS micro force sensor (centre cantilever)
channels: 3
# Channel order on the wire: shear x, normal z, moment about y.
outputs: [force.x, force.z, torque.y]
scale: [7.4506e-8, 2.9802e-7, 7.4506e-10]   # N, N, N m per count
offset: [0, 0, 0]
rated: [0.5, 2.0, 0.005]                     # |force.x| N, |force.z| N, |torque.y| N m
adc_range: [-8388608, 8388607]
temperature:
  scale: 0.00390625     # degC per count (1/256, a common on-chip sensor step)
  offset: 0.0           # degC at 0 counts
  reference: 25.0       # degC at which scale and offset hold
  zero_drift: [1.0e-5, 4.0e-5, 1.0e-7]   # SI per K
  span_drift: [-2.0e-4, -2.0e-4, -2.0e-4] # 1/K
