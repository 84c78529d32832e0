"""The oracle reference: the policy sees the true task parameters (an upper reference, not a meta-RL method)."""
