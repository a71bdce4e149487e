# The live path without hardware: both sensor emulators speak their byte protocols on ptys (the
# values of scene paper's simulation), both real drivers read them, an emulated stage plays the
# same drag, and the model node and the slip detector run on the drivers' output. The emulators
# and the stage start together, so forces and stage share one time origin. One drag: 4 s.
session: emulated_rig
fingertip: paper
motion: stage
duration: 4.0
source:
  kind: emulator
outputs:
  detector: true
  model: true
