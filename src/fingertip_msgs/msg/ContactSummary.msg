# Scalar summary of the fingertip contact: what a plot or a controller wants at a glance.
# Named scalar fields (no arrays) so that PlotJuggler and Foxglove plot them directly. SI units.

std_msgs/Header header

float64 total_friction         # sum of f_k over the ends (ChainState.friction sign) [N] (the paper's Fig. 4)
float64 total_normal_force     # sum of F_n,k [N]
float64 friction_moment        # moment about the equator of the friction forces, sum f_k * h [N m]
float64 stick_ratio            # stuck ends / ends in contact [-], 1 = full stick, 0 = gross slip
uint32 count_stuck             # ends in STATE_STICK [-]
uint32 count_slipping          # ends in STATE_SLIP [-]
uint8 centre_state             # ChainState.STATE_* of the centre cantilever (k = 0)
float64 centre_shear           # centre cantilever's base reaction, k_b,0 (s - X_0) [N]
float64 centre_normal          # centre cantilever's normal force F_n,0 [N]
bool gross_slip                # true once every end in contact slides
float64 time_to_gross_slip     # predicted time until gross slip [s]; 0 once it happened; NaN: unknown
