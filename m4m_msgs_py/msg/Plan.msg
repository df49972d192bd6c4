# A retrieval plan (Ψ): the pushes in execution order, then the retrieval.

string scene_name     # Scene.name of the problem it solves
string algorithm      # 'm4m' or 'm4m_hat'
uint32 seed           # the seed it was planned with (same scene + seed = same plan)
PlanStep[] steps      # executed in order, with a settling period after each
