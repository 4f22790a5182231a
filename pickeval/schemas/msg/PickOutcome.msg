# Result of an attempt, published when the item is placed or the failure is known.
uint8 SUCCESS=0
uint8 NO_PICK=1
uint8 DROP_IN_TOTE=2
uint8 AMNESTY=3
uint8 MULTIPICK=4
uint8 MISPICK=5
uint8 DAMAGE=6
std_msgs/Header header
string cell_id
uint64 attempt_id
uint8 code
string code_name
uint32[] lifted_instance_ids   # instance ids (in the scene's instance image) that left the tote
float32 duration               # seconds from attempt to outcome
