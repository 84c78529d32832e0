"""PPO and SAC agents on stable-baselines3."""
