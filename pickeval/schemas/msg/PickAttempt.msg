# The executed candidate. header.stamp is the start of execution.
std_msgs/Header header
string cell_id
uint64 attempt_id                    # unique per cell, increasing
builtin_interfaces/Time scene_stamp  # capture stamp of the scene the pick was planned on
string policy                        # policy that chose the candidate (standard, random, ...)
pickeval_msgs/PickCandidate candidate
# Geometry of the gripper in its own frame (m): x along the wrist axis, y across it.
float32[] cup_x
float32[] cup_y
float32 cup_radius
# The tote presented at the station, e.g. its barcode or licence plate (format 3); empty where the cell
# does not know it. Logs of recorders without this field are read with a null tote_id.
string tote_id
# The logging policy's side of the choice (format 4), for off-policy evaluation: the probability with
# which the policy executed this candidate, given the scene's candidates (1.0 for a deterministic
# policy; NaN where the cell does not know it), and the policy's parameters (NaN where it has none).
# Logs of recorders without these fields are read with nulls.
float64 propensity
float64 policy_epsilon               # epsilon-greedy: share of uniformly drawn picks
float64 policy_temperature           # softmax: temperature over the candidates' scores
