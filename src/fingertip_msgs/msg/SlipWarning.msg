# A warning that the fingertip contact is slipping or about to. Subscribe to this from
# your grasp controller. Evidence is given as parallel name/value arrays so that any
# detector can say what triggered it without a new message type. SI units.

uint8 KIND_INCIPIENT = 0            # partial slip at the contact edge: no action needed yet
uint8 KIND_CENTRE_ZONE_SLIP = 1     # the centre zone slides: gross slip is close, react now
uint8 KIND_GROSS_SLIP = 2           # every end slides: the contact has let go

uint8 SOURCE_SENSOR = 0             # derived from measured forces (micro sensor, load cell)
uint8 SOURCE_MODEL = 1              # derived from the cantilever-chain model

std_msgs/Header header              # stamp: time of the evidence that raised the warning
uint8 kind                          # KIND_*
uint8 source                        # SOURCE_*
float64 lead_time                   # predicted time from this warning to gross slip [s]; NaN: unknown
float64 confidence                  # [0, 1]
string[] evidence_names             # e.g. "centre_normal_drop" (names carry their unit suffix if any)
float64[] evidence_values           # values matching evidence_names, SI units
