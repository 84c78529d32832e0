# RNN-HN on every family (Beck et al., 2022; jacooba/hyper). In the paper preset the GRU reads the last 400
# transitions of the trial (the whole trial of 2 Pendulum episodes). Budgets: configs/families/<family>.yaml.
method:
  episodes_per_trial: 2
  task_embed_dim: 25
  hidden_size: 128
presets:
  paper:
    method: {history_length: 400}
  cpu:
    # a GRU over 400 steps per sample (three of them for SAC) is hours on one core: the cpu preset reads the
    # last 16 transitions of the trial and uses a 32-unit GRU
    method: {history_length: 16, hidden_size: 32}
