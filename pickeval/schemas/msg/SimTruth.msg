# Hidden physics of one simulated attempt; never part of the observation.
std_msgs/Header header
string cell_id
uint64 attempt_id
uint32 target_item              # catalogue-independent item uid of the target
float32[] cup_seal              # seal quality in [0, 1] per activated cup, in cup order
uint32[] cup_item               # item uid under each activated cup (0: none)
float32 lift_force              # N, sum over sealed cups
float32 required_force          # N, weight plus transport load of what was lifted
float32 force_margin            # lift_force / required_force - 1
float32 torque_margin           # 1 - torque demand / torque capacity
uint32[] lifted_items           # item uids lifted off the tote
float32 p_success               # probability of success under the model
string code_name
