# A sparse 3-D occupancy grid, used for the negative goal region (NGR): the volume the robot
# sweeps while retrieving the object of interest (reference implementation: 1 cm voxels).
#
# Cell (i, j, k), 0 <= i < size_x, 0 <= j < size_y, 0 <= k < size_z, covers
#   origin + [i, i + 1) * resolution along x (likewise j along y and k along z)
# in header.frame_id. Its linear index is i + size_x * (j + size_y * k).
# Only occupied cells are listed (a dense 1 cm grid over the shelf would be 8 MB).

std_msgs/Header header
geometry_msgs/Point origin         # minimum corner of cell (0, 0, 0) [m]
float64 resolution                 # edge length of a cubic cell [m], > 0
uint32 size_x                      # number of cells along x
uint32 size_y                      # number of cells along y
uint32 size_z                      # number of cells along z
uint32[] occupied_indices          # linear indices of the occupied cells, ascending, no repeats
