# Where a retrieval planning run spent its time and effort. Times are wall-clock seconds.

float64 planning_time        # the whole run [s]
float64 simulation_time      # PyBullet validation of candidate pushes and of the plan [s]
float64 mapf_time            # MAPF (CBS) [s]
float64 retrieval_time       # retrieval planning (grasp, approach, extraction) and the NGR [s]
float64 push_planning_time   # push planning [s]
uint32 cbs_calls             # number of MAPF problems solved
uint32 pushes_simulated      # candidate pushes simulated
uint32 pushes_committed      # pushes accepted into the plan
uint32 iterations            # iterations of the M4M loop
