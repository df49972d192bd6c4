# robot_state: /robot_description, /tf and /tf_static of the PR2, the shelf and the objects.
# ros2 run m4m_ros robot_state --ros-args --params-file config/robot_state.yaml
robot_state:
  ros__parameters:
    use_sim_time: true                   # stamps of /tf_static follow sim_pr2's /clock
    urdf: pr2.urdf                       # in urdf/, or a path
    joint_states_topic: /joint_states
    scene_topic: /scene_ingestion/scene  # shelf (static) and initial object frames
    detections_topic: detections         # object poses (sim_pr2 publishes its own here)
    frame_id: base_footprint
