# mapf_planner: ~/plan_mapf, CBS over the movables (m4m_ros/nodes/mapf_planner.py).
# cbs.* = m4m_core.mapf.options.CbsOptions (1:1); defaults = the reference's CBS.
mapf_planner:
  ros__parameters:
    cbs.time_limit: 30.0            # s, on top of the request's budget
    cbs.focal_weight: 1.0           # 1: optimal CBS
    cbs.max_time_steps: 300
    cbs.constraint_kind: geometric
