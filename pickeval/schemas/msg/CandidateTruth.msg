# The cell's truth of every candidate of one scene (synthetic cells that log it: `candidate_truth = true`):
# the outcome distribution each candidate would have met had it been executed, from the same physics,
# the same tote and the same vacuum variation as the executed one. Never an observation, never a model
# input. header.stamp is the scene's capture stamp.
std_msgs/Header header
string cell_id
builtin_interfaces/Time scene_stamp  # capture stamp of the scene whose candidates these are
uint32[] candidate_index             # as in the scene's PickCandidateArray
# Probabilities per candidate, in the order of candidate_index; an empty array: the cell does not know
# that code's probability (NaN: it does not know it for that candidate).
float32[] p_success
float32[] p_no_pick
float32[] p_drop_in_tote
float32[] p_amnesty
float32[] p_multipick
float32[] p_mispick
float32[] p_damage
