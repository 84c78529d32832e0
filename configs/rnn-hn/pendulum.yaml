# RNN-HN on Pendulum (Beck et al., 2022; jacooba/hyper). The GRU reads the whole trial of 2 episodes in the
# paper preset. Budgets: families/pendulum.yaml.
method:
  episodes_per_trial: 2
  task_embed_dim: 25
  hidden_size: 128
presets:
  paper:
    method: {history_length: 400}
  cpu:
    # a GRU over 400 steps per sample (three of them for SAC) is hours on one core: the cpu preset reads the
    # last 32 transitions of the trial and uses a smaller GRU
    method: {history_length: 32, hidden_size: 64}
