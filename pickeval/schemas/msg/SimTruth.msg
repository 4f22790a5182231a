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
# Hidden properties of the target item (format 2); the images only hint at them.
uint8 target_class              # semantic class index of the target
float32 porosity                # 0 airtight .. 1 no vacuum holds
float32 wrap                    # 0 none .. 1 loose film overwrap
float32 mass                    # kg
float32 nominal_mass            # kg: what the target's class and size suggest
float32 com_x                   # m, centre of mass in the item frame (long axis), from the footprint centre
float32 com_y                   # m, across the long axis
float32 com_pick_distance       # m, from the pick point to the centre of mass, in the image plane
float32 compliance              # 0 rigid .. 1 conforms to a cup
float32 fragility               # 0 robust .. 1 breaks easily
float32 fill                    # share of a container's volume that holds its contents; nan: not a container
float32 p_success_benign        # p_success of the same attempt had the target's hidden properties done no harm
# What geometry decides beyond the observation (format 3).
float32 p_rider                 # probability that an item resting on the target rides along (R of the physics)
