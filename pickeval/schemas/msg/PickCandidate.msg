# One pick proposed by the engineered picker.
uint32 candidate_index      # index within its PickCandidateArray
uint32 target_instance_id   # instance id of the target segment
float32 pixel_u             # pick point, image column (px)
float32 pixel_v             # pick point, image row (px)
geometry_msgs/Point point   # pick point in the camera frame (m)
geometry_msgs/Vector3 approach  # unit approach direction in the camera frame (into the surface)
float32 wrist_rotation      # rotation of the gripper about the approach (rad)
uint32 cup_mask             # bit i set: cup i of the gripper is activated
float32 score               # the engineered picker's score, higher is better
