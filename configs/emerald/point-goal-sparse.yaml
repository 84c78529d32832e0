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
    # Pendulum's cpu preset has ~590 ARM updates (30 epochs over 5k transitions) at a 10x learning rate; here the
    # same number of updates over 3k transitions (50 epochs) leaves 7k of the family's 10k steps to the policy.
    method: {offline_steps: 3000, epochs: 50, learning_rate: 0.001}
