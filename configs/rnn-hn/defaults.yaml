# RNN-HN on every family (Beck et al., 2022; jacooba/hyper). SAC carries the GRU state through the whole trial,
# as the original does, and learns from sampled chunks of trials; PPO reads the last history_length transitions
# of the trial (paper preset: 400, the whole trial of 2 Pendulum episodes). Budgets: configs/families/<family>.yaml.
method:
  episodes_per_trial: 2
  task_embed_dim: 25
  hidden_size: 128
  sequence_length: 64
  burn_in: 8
presets:
  paper:
    method: {history_length: 400}
  cpu:
    # A 32-unit GRU; SAC: 16-step chunks after a 4-step burn-in, memory the whole trial; PPO: the last 16
    # transitions of the trial (a GRU over 400 steps per PPO sample is hours on one core).
    method: {history_length: 16, hidden_size: 32, sequence_length: 8, burn_in: 0}
