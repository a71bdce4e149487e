# The paper's simulation (section 3.3): r = 10 mm, d_n = 2 mm, dr = dr0 = 1 mm, l0 = 1 mm,
# E = 0.2032 MPa, v = 2 mm/s, N = 6 (13 cantilevers in contact).
# Not in the paper, stated wherever results are shown: density (polyurethane gel, assumed),
# damping (none, the paper's equations), mu (the paper gives none).
# mu is calibrated so that gross slip happens at t_A = 2 s with the event-driven solver:
#   python -m fingertip_model.calibration --write   (fingertip_model/calibration.py)
name: paper
radius: 10 mm
depth: 2 mm
dr: 1 mm
dr0: 1 mm
l0: 1 mm
youngs_modulus: 0.2032 MPa
density: 1100 kg/m^3
inertia: paper
damping_ratio: 0
velocity: 2 mm/s
duration: 3 s
mu_s: 0.11889835551182025
mu_k: 0.11889835551182025
