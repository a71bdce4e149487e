# A slip event that is known to have happened: ground truth in the bundled synthetic bags,
# and the model's own record of each first slip. SI units.

uint8 KIND_END_FIRST_SLIP = 0       # cantilever `cantilever` slid for the first time
uint8 KIND_CENTRE_SLIP = 1          # the centre cantilever (k = 0) slid for the first time
uint8 KIND_GROSS_SLIP = 2           # the last end started to slide (t_A)

std_msgs/Header header              # stamp: the time of the event
uint8 kind                          # KIND_*
int32 cantilever                    # index k of the cantilever concerned; 0 for gross slip
