# EMERALD on Pendulum: the paper's Tables 10 and 11, Pendulum column, except the latent size.
# Table 10 lists a latent size of 2, below Pendulum's 3-D state: a 2-D x loses sin(theta) (linear R^2 0.1-0.2
# after ARM training, against 1.0 with 8; docs/results.md) and no policy can swing up from it. 8 is the released
# code's Pendulum setting; --set method.latent_dim=2 restores the table's value.
method:
  latent_dim: 8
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
    # 30 epochs over 5k transitions are ~600 ARM updates instead of the paper's ~600k: a 10x learning rate
    # brings the reward loss down as far in that budget (0.1 against 7.6 at 1e-4).
    method: {offline_steps: 5000, epochs: 30, learning_rate: 0.001}
