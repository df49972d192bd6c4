"""Pictures of scenes and plans (matplotlib Agg for top-down views; no display needed)."""
