"""Baseline MAMO planners the paper compares M4M against (paper §V, "Baselines")."""
