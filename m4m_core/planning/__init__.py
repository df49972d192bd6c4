"""Motion planning for the retrieval: grasps, joint-space search, trajectories, the NGR."""
