# All candidates of one capture; header.stamp equals the capture stamp of the images.
std_msgs/Header header
string cell_id
pickeval_msgs/PickCandidate[] candidates
