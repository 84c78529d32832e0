"""EMERALD: task-aware abstract representation models for meta-RL (the paper's method)."""
