"""HalfCheetah (volume, direction) task families on gymnasium's MuJoCo envs."""
