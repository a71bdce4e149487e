# The paper's drag simulated: the model node alone on scene paper's scripted drag (2 mm/s for
# 3 s, 2 mm deep), mu from the scene (calibrated for gross slip at t_A = 2 s). No sensors, so no
# replay, drivers or detector; the model's outputs are recorded to <session folder>/record.
session: paper_simulated
fingertip: paper
motion: scene
source:
  kind: none
outputs:
  model:
    mu: scene
  record: true
