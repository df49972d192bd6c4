# A violated interaction constraint found in simulation or execution.

uint8 TILT=0                       # an object tilted more than the limit from its initial pose
uint8 SPEED=1                      # an object moved faster than the linear speed limit
uint8 ANGULAR_SPEED=2              # an object turned faster than the angular speed limit
uint8 FELL_OFF_SHELF=3             # an object left the shelf
uint8 IMMOVABLE_CONTACT=4          # something touched an immovable obstacle
uint8 SHELF_CONTACT=5              # the robot touched the shelf
uint8 WRONG_OBJECT_GRASPED=6       # the gripper closed on another object than the OoI
uint8 GRASP_FAILED=7               # the OoI was not held after grasping or during extraction
uint8 DISCONTINUOUS_TRAJECTORY=8   # consecutive points jump (or the start differs from the arm state)

int32 ROBOT=-1                     # object_id / other_id of the robot
int32 NO_OBJECT=-2                 # other_id when no second body is involved

uint8 kind                         # one of the constants above
int32 object_id                    # the object whose constraint is violated (ROBOT for SHELF_CONTACT, DISCONTINUOUS_TRAJECTORY)
int32 other_id                     # the other body of a contact (an object id or ROBOT), else NO_OBJECT
float64 time                       # [s] since the start of the trajectory
int32 step_index                   # the plan step or candidate trajectory it happened in
float64 value                      # measured quantity: TILT [rad], SPEED [m/s], ANGULAR_SPEED [rad/s], else 0
float64 limit                      # the limit it exceeded, same unit; 0 where no limit applies
geometry_msgs/Point position       # where it happened: object_id's centre at `time` [m], scene frame
string detail                      # human-readable explanation
