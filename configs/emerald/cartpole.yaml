# EMERALD on CartPole: the paper's Tables 10 and 11, CartPole column.
method:
  latent_dim: 8
  context_dim: 4
  hidden_dim: 32
  reward_hidden_dim: 64
  history_length: 100
  learning_rate: 0.0001
  weight_decay: 0.00001
  beta: 0.01
  offline_tasks: 5
  batch_size: 256
presets:
  paper:
    method: {offline_steps: 50000, epochs: 50}
    agent: {learning_rate: 0.0003, gamma: 0.99}
  cpu:
    # ~600 ARM updates instead of the paper's tens of thousands: a 10x learning rate compensates.
    method: {offline_steps: 5000, epochs: 30, learning_rate: 0.001}
