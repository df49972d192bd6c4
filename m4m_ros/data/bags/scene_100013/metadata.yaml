rosbag2_bagfile_information:
  compression_format: ''
  compression_mode: ''
  custom_data: null
  duration:
    nanoseconds: 2763567154
  files:
  - duration:
      nanoseconds: 2763567154
    message_count: 16
    path: scene_100013.mcap
    starting_time:
      nanoseconds_since_epoch: 1798206226384427625
  message_count: 16
  relative_file_paths:
  - scene_100013.mcap
  ros_distro: rosbags
  starting_time:
    nanoseconds_since_epoch: 1798206226384427625
  storage_identifier: mcap
  topics_with_message_count:
  - message_count: 16
    topic_metadata:
      name: /detections
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 854775807
          sec: 9223372036
        depth: 0
        durability: volatile
        history: keep_last
        lifespan:
          nsec: 854775807
          sec: 9223372036
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 854775807
          sec: 9223372036
        reliability: reliable
      serialization_format: cdr
      type: m4m_msgs/msg/ObjectDetectionArray
      type_description_hash: 
        RIHS01_869a6cf02c499fa55edfdfa4c6a69f2b336de6c2726ccb05272d7fd352bce66b
  version: 9
