"""The RMF-RL baseline."""
