# executor: the ExecutePlan action server (/executor/execute_plan; /execute_plan deprecated).
# ros2 run m4m_ros executor --ros-args --params-file config/executor.yaml
executor:
  ros__parameters:
    use_sim_time: true                   # follow sim_pr2's /clock; false on a real robot
    controller_name: r_arm_controller
    gripper_controller_name: r_gripper_controller
    joint_states_topic: /joint_states
    goal_tolerance: 0.02                 # rad per joint (PR2 r_arm_controller)
    goal_time_tolerance: 0.6             # s (PR2 goal_time)
    joint_states_timeout: 2.0            # wall s without /joint_states -> CONTROLLER_TIMEOUT
    settle_duration: 2.0                 # s after each plan step (validator: 2)
    push_gripper_position: 0.2           # rad
    gripper_open_position: 0.5           # rad
    gripper_motion_duration: 1.0         # s, the grasp opening and closing
    gripper_speed: 0.5                   # rad/s, other finger moves
    collect_violations: true
    violations_topic: /sim_pr2/violations
    status_topic: /sim_pr2/status
    trajectory_interface: topic          # topic: /<controller>/joint_trajectory; action: FollowJointTrajectory
