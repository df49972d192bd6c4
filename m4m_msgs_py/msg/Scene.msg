# A shelf retrieval problem (m4m_core.scene.model.Scene).

std_msgs/Header header        # frame_id: the planning frame (base_footprint); stamp: when observed
string name                   # identifier, e.g. the benchmark id '300000'
SceneObject[] objects         # every object, shelf parts included, in id order
int32 ooi_id                  # id of the object of interest; an IMMOVABLE object of this scene
bool has_pregrasp             # false: no published pre-grasp, ignore `pregrasp`
geometry_msgs/Pose pregrasp   # pre-grasp pose of the gripper's planning frame [m]
