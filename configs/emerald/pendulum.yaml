# EMERALD on Pendulum: the paper's Tables 10 and 11, Pendulum column.
method:
  latent_dim: 2
  context_dim: 12
  hidden_dim: 32
  reward_hidden_dim: 8
  history_length: 100
  learning_rate: 0.0001
  weight_decay: 0.00001
  beta: 0.01
  offline_tasks: 11
  batch_size: 256
presets:
  paper:
    method: {offline_steps: 50000, epochs: 3000}
    agent: {learning_rate: 0.0001, gamma: 0.99}
  cpu:
    method: {offline_steps: 5000, epochs: 30}
