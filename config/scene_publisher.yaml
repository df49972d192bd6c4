# scene_publisher: perception stand-in, a scene as ObjectDetectionArray (m4m_ros/nodes/scene_publisher.py).
scene_publisher:
  ros__parameters:
    scene: '100013'                         # a scene file or a reference scene id
    rate: 5.0                               # [Hz]
    frame_id: base_footprint
    object_database: object_database.yaml
    score: 1.0
