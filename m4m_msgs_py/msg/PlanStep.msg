# One trajectory of a plan: a push of a movable object, or the final retrieval of the OoI.

uint8 PUSH=0
uint8 RETRIEVE=1

uint8 kind                                   # PUSH or RETRIEVE
int32 object_id                              # the pushed object (PUSH) or the OoI (RETRIEVE)
int32 grasp_index                            # RETRIEVE: index of the grasp used; PUSH: -1
uint32 grasp_point_index                     # RETRIEVE: trajectory point where the gripper closes
trajectory_msgs/JointTrajectory trajectory   # right-arm joint trajectory [rad, s]
float64[] times_from_start                   # [s] each point's time as planned (a Duration holds whole ns); empty: the Durations
