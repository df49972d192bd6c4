# What the simulation of one candidate trajectory found.

bool simulated                # false: skipped (stop_at_first_valid after an earlier valid candidate)
bool valid                    # simulated, no constraint violated, and a push moved its object
Violation[] violations        # step_index = the candidate's index in the request
ObjectPose[] final_poses      # every non-shelf object after the trajectory and the settling period
int32[] moved_ids             # objects whose final pose differs from their scene pose
float64 simulation_time       # wall-clock time spent on this candidate [s]
float64 simulated_duration    # simulated time of the run, committed steps included [s]
float64 resumed_duration      # of simulated_duration, the time resumed from a snapshot [s]
bool retrieved                # a retrieval candidate: the OoI came out of the shelf unviolated
