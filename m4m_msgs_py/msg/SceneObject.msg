# One rigid object of a shelf scene (m4m_core.scene.model.SceneObject).
# Poses are in the frame of the enclosing Scene's header; SI units (REP-103).

# shape: m4m_core Shape.BOX and Shape.CYLINDER
uint8 BOX=0
uint8 CYLINDER=1

# kind: m4m_core ObjectKind
uint8 SHELF=0       # a static part of the shelf (floor, walls, top); mass 0
uint8 IMMOVABLE=1   # must never be touched, by the robot or another object (the OoI is one)
uint8 MOVABLE=2     # may be pushed, within the interaction constraints

int32 id                            # unique within the scene (shelf parts are 1-5 in the benchmark)
string name                         # optional label, e.g. the object-database class
uint8 shape                         # BOX or CYLINDER
uint8 kind                          # SHELF, IMMOVABLE or MOVABLE
geometry_msgs/Pose pose             # pose of the object's centre [m], unit quaternion
geometry_msgs/Vector3 half_extents  # half sizes along the object's own x, y, z [m]; cylinder: (r, r, h/2)
float64 mass                        # [kg]; 0 only for SHELF parts (static bodies)
float64 friction                    # lateral Coulomb friction coefficient, dimensionless, >= 0
