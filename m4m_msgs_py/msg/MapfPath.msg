# The MAPF path of one movable object: one grid cell per time step (4-connected moves or waits).
# The grid is anchored at the scene frame's origin: cell (cx, cy) is centred at
# (cx * cell_size, cy * cell_size). The object's z, roll, pitch and yaw stay as in the scene.

int32 object_id        # the movable object
float64 cell_size      # grid resolution [m] (reference implementation: 0.01)
int32[] cells_x        # cell index along x at time step t = 0, 1, ...; same length as cells_y
int32[] cells_y        # cell index along y at time step t
bool moved             # true if the first and last cells differ (the object must be pushed)
