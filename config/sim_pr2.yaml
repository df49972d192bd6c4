# sim_pr2: the simulated PR2 right arm, gripper and shelf scene (stand-in for r_arm_controller).
# ros2 run m4m_ros sim_pr2 --ros-args --params-file config/sim_pr2.yaml
sim_pr2:
  ros__parameters:
    scene: ''                            # file or reference id, quoted ('000010'); '' = scene_topic
    scene_topic: /scene_ingestion/scene  # m4m_msgs/Scene, latched
    controller_name: r_arm_controller    # subscribes /<controller_name>/joint_trajectory
    gripper_controller_name: r_gripper_controller
    real_time_factor: 1.0                # simulated s per wall s, [0.01, 100]
    joint_state_rate: 50.0               # /joint_states, Hz (wall)
    object_pose_rate: 10.0               # detections, Hz (wall)
    status_rate: 10.0                    # ~/status, Hz (wall)
    publish_clock: true                  # /clock = simulated time (use_sim_time:=true elsewhere)
    clock_rate: 100.0                    # /clock, Hz (wall)
    frame_id: base_footprint
    object_database: object_database.yaml # classes of the detections
    detections_topic: ~/detections       # simulated poses; scene_ingestion reads detections
    # Interaction constraints and motors: the validator's ConstraintOptions / ExecutionOptions.
    constraints:
      max_tilt: 0.4363323129985824       # rad (25 deg)
      max_linear_speed: 1.0              # m/s
      max_angular_speed: 2.0             # rad/s
    execution:
      grasp_tolerance: 0.03              # m
      maximal_coordinates: true          # objects as rigid bodies; false: the reference's multibodies
    live:
      grasp_min_opening: 0.3             # rad
      hold_final_point: true
