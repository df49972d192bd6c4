# mapf_planner: ~/plan_mapf, CBS over the movables (m4m_ros/nodes/mapf_planner.py).
# cbs.* = m4m_core.mapf.options.CbsOptions (1:1); defaults = the reference's CBS.
# push_room.* = m4m_core.planning.push_room.PushRoomOptions (1:1): a goal that moves an object
# must leave a free box for the fingers behind it (our addition; enabled: false = the paper).
# prioritised.* = m4m_core.mapf.prioritised.PrioritisedOptions (1:1): prioritised planning when
# CBS reaches its limits (our addition; enabled: false = the paper's CBS alone).
mapf_planner:
  ros__parameters:
    cbs.time_limit: 30.0            # s, on top of the request's budget
    cbs.max_expansions: 3000        # constraint-tree expansions (machine-independent limit)
    cbs.max_low_level_expansions: 1000000  # low-level states, all searches of one solve
    cbs.focal_weight: 1.0           # 1: optimal CBS
    cbs.max_time_steps: 300
    cbs.constraint_kind: geometric
    cbs.goal_heuristic: false       # true: A* low level once an agent's searches grow (ours)
    cbs.goal_heuristic_after: 10000 # low-level states of one agent before its searches are A*
    push_room.enabled: true
    push_room.standoff: 0.05        # m, = arm_planner push.standoff
    push_room.height: 0.03          # m above the shelf floor, = arm_planner push.push_height
    push_room.finger_length: 0.04   # m behind the push start
    push_room.width: 0.03           # m
    push_room.thickness: 0.02       # m
    prioritised.enabled: true
    prioritised.orders: 8           # priority orders tried
    prioritised.seed: 0             # seed of the shuffled orders
