# arm_planner: ~/plan_retrieval (with the NGR) and ~/plan_push (m4m_ros/nodes/arm_planner.py).
# ros2 run m4m_ros arm_planner --ros-args --params-file config/arm_planner.yaml
# push.* = m4m_core.planning.push.PushOptions, ngr.* = m4m_core.planning.ngr.NGROptions (1:1).
arm_planner:
  ros__parameters:
    ik_restarts: 32                 # IK restarts of the push planner (as `m4m plan`)
    push.sigma: 0.025               # m, push-point sampling spread
    push.push_height: 0.03          # m above the shelf floor
    push.standoff: 0.05             # m before the object
    push.samples: 1
    push.start_clearance: 0.01      # m: push starts nearer an object are redrawn (reference 1 cm)
    push.start_draws: 20            # draws per sample until a push start is clear
    push.approach_speed_fraction: 0.3  # of the velocity limits; the push itself uses 0.1
    push.retreat_speed_fraction: 0.3   # of the velocity limits, backing out along the push
    push.partial_pushes: true       # keep the part of a push the arm can follow (not in the paper)
    push.min_partial_advance: 0.03  # m a partial push's tool must go past the stand-off
    ngr.resolution: 0.01            # m (reference: 1 cm voxels)
    ngr.bounds_min: [0.25, -1.0, 0.70]
    ngr.bounds_max: [1.15, 0.0, 1.15]
