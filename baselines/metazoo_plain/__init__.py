"""The plain agents as a method: the policy sees the raw state, nothing else."""
