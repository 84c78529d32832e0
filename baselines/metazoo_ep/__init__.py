"""The PPO-EP baseline."""
