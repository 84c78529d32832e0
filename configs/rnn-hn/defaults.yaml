# RNN-HN on every family (Beck et al., 2022; jacooba/hyper). The GRU state is carried through the whole trial,
# as the original does; learning unrolls it over chunks of sequence_length steps of a trial (SAC: sampled, after
# burn_in steps; PPO: the rollout cut into pieces). Budgets: configs/families/<family>.yaml.
method:
  episodes_per_trial: 2
  task_embed_dim: 25
  hidden_size: 128
  sequence_length: 64
  burn_in: 8
presets:
  cpu:
    # A 32-unit GRU and 8-step chunks without burn-in (the cost of an unroll grows with its steps); the
    # memory is still the whole trial.
    method: {hidden_size: 32, sequence_length: 8, burn_in: 0}
