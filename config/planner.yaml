# planner: the Retrieve action ~/retrieve (/retrieve deprecated) and ~/retrieve_object (m4m_ros/nodes/planner.py).
# The M4MOptions fields, 1:1, except the per-request budget, seed and algorithm, the push options
# (arm_planner.yaml) and the in-process simulator pool's workers.
planner:
  ros__parameters:
    object_order: paper             # 'paper' (Algorithm 1) or 'random' (reference code)
    candidates_per_push: 1
    selection: first                # the valid candidate committed: 'first' or 'closest' to the MAPF goal
    simulate_final: true
    retrieval_attempts: 2
    reuse_simple_retrieval: true    # π̂ as the retrieval when every movable is outside its NGR
    clear_retrieval_rounds: 2
    replan_after: 20                # failed loop iterations before CBS replans (0: never)
    forbidden_half_angle: 0.7853981633974483  # rad, cone of a failed direction (probes off)
    probe_directions: 8             # directions probed per failed object (0: off)
    probe_distance: 0.05            # m
    max_undone_pushes: 8            # pushes undone when CBS has no (untried) solution after them (0: never)
    robust_worlds: 0                # perturbed worlds a push and the plan must also hold in (0: off)
    robust_min_fraction: 1.0        # share of them that must hold
    # the uncertainty model of the perturbed worlds (m4m_core.sim.uncertainty)
    uncertainty.position_sigma: 0.003     # m, each of x and y
    uncertainty.yaw_sigma: 0.03           # rad
    uncertainty.mass_scale: [0.7, 1.3]
    uncertainty.friction_scale: [0.8, 1.2]
    uncertainty.max_redraws: 20
    # rad, the arm's start configuration (the home configuration, m4m_core.robot.pr2)
    start_q: [-1.68651, -0.184315, -1.67611, -1.66215, 0.285096, -0.658798, 1.41563]
    # PlannerNodeOptions (m4m_ros/nodes/planner.py): names are read at start (read-only).
    arm_planner: /arm_planner
    mapf_planner: /mapf_planner
    validators: ['']                # ['']: every .../validate service found
    scene_topic: /scene_ingestion/scene
    get_scene_service: /scene_ingestion/get_scene
    execute_action: /executor/execute_plan
    discovery_timeout: 5.0          # s
    call_margin: 10.0               # s added to the remaining budget per call
    validation_timeout: 60.0        # s per SimulatePush call
    execution_timeout: 600.0        # s
    min_push_displacement: 0.01     # m
