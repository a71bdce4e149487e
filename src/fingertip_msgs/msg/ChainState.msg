# Per-cantilever state of the cantilever-chain model, one entry per cantilever in
# contact, ordered k = -N .. N (so index[i] == i - N). Published on its own topic,
# apart from the scalar ContactSummary, because the arrays are long.
# All quantities are tangential along the drag direction (x) unless stated. SI units.

uint8 STATE_STICK = 0          # free end held by static friction
uint8 STATE_SLIP = 1           # free end sliding, kinetic friction against its velocity

std_msgs/Header header         # stamp: simulation or measurement time of this state

float64 base_position          # s(t): tangential position of the fingertip base [m]
float64 base_velocity          # s'(t) [m/s]

int32[] index                  # cantilever index k [-]
float64[] rest_position        # x_k = k * l0, free-end position before the drag [m]
float64[] position             # X_k: absolute tangential position of the free end [m]
float64[] velocity             # X_k' [m/s]
float64[] friction             # f_k of MODEL.md: the surface pushes the free end with -f_k, so
                               # f_k > 0 resists a drag towards +x [N]
float64[] normal_force         # F_n,k [N]
uint8[] state                  # STATE_* per cantilever
float64[] first_slip_time      # time of the first slip since the drag began [s]; NaN: not yet
