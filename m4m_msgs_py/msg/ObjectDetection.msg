# One detected object, shaped like vision_msgs/Detection3D with a single hypothesis
# (vision_msgs is not on PyPI). Frame: the enclosing ObjectDetectionArray's header.

string id                   # tracking id, stable across messages (Detection3D.id); m4m: the object id
string class_id             # object-database class; selects shape, size, mass, friction, movability
float64 score               # detection confidence in [0, 1]
geometry_msgs/Pose pose     # pose of the object's centre [m]
geometry_msgs/Vector3 size  # optional measured full bounding-box size [m] (BoundingBox3D.size);
                            # all zeros: unknown, the object database gives the size
