# EMERALD on Meta-World ML10. The paper's Tables 10 and 11 give no Meta-World column; the
# HalfCheetah column (the other high-dimensional family) is used, with offline data from 50 of the 500 training tasks (5 per class on average).
method:
  latent_dim: 10
  context_dim: 4
  hidden_dim: 128
  reward_hidden_dim: 128
  history_length: 100
  learning_rate: 0.0001
  weight_decay: 0.00001
  beta: 0.01
  offline_tasks: 50
  batch_size: 256
presets:
  paper:
    method: {offline_steps: 500000, epochs: 300}
  cpu:
    method: {offline_steps: 5000, epochs: 20}
