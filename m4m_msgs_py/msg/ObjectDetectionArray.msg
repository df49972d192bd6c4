# The perception input of scene_ingestion, shaped like vision_msgs/Detection3DArray.

std_msgs/Header header           # frame_id: the frame of every detection's pose
ObjectDetection[] detections
