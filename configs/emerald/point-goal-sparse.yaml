# EMERALD on point-goal-sparse: the settings of configs/emerald/point-goal.yaml, which says where they come
# from (the same robot and goals; only the reward differs).
method:
  latent_dim: 8
  context_dim: 4
  hidden_dim: 32
  reward_hidden_dim: 32
  history_length: 20
  learning_rate: 0.0001
  weight_decay: 0.00001
  beta: 0.01
  offline_tasks: 21
  batch_size: 256
presets:
  paper:
    method: {offline_steps: 50000, epochs: 3000}
  cpu:
    # As on Pendulum's cpu preset: 30 epochs over 5k transitions with a 10x learning rate.
    method: {offline_steps: 5000, epochs: 30, learning_rate: 0.001}
