# A batch of frame transforms, each from header.frame_id to child_frame_id.
geometry_msgs/TransformStamped[] transforms
