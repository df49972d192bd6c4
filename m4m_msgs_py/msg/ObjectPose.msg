# The pose of one scene object, e.g. after a simulated or executed push.

int32 id                  # SceneObject.id
geometry_msgs/Pose pose   # pose of the object's centre [m] in the scene frame
