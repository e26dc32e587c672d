"""Classical baselines: the 3-D adapted BUG2 planner."""
