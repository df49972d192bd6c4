# scene_ingestion: detections + object database -> latched ~/scene (m4m_ros/nodes/scene_ingestion.py).
scene_ingestion:
  ros__parameters:
    object_database: object_database.yaml   # a path, or a file of the shipped config folder
    ooi_id: 7                               # the object of interest of reference scene 100013
    ooi_class: ''                           # used instead when ooi_id is -1
    frame_id: base_footprint                # detections in another frame are rejected
    shelf: reference                        # the benchmark shelf, parts 1-5
    scene_name: ''
    check_geometry: true                    # containment, resting, interpenetration
