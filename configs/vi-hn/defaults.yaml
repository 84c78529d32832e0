# VI-HN on every family (Beck et al., 2022; jacooba/hyper): VariBAD's VAE, unchanged, and a hypernetwork.
# A 10-d belief and both decoders, as VariBAD (DESIGN §12). Budgets: configs/families/<family>.yaml.
method:
  task_embed_dim: 25
  episodes_per_trial: 2
  latent_dim: 10
  decode_reward: true
  decode_state: true
  kl_weight: 0.1
  learning_rate: 0.001
presets:
  paper:
    method: {buffer_trials: 10000, batch_trials: 10, update_every: 200}
  cpu:
    # 8 VAE gradient steps every 400 env steps: 600 in a 30k-step run (EMERALD's ARM gets about 600), about
    # 0.2 s each on one core (a GRU over 5 trials of 400 steps, forward and backward). Fewer trials per batch
    # and a smaller buffer than the paper preset keep it within minutes.
    method: {buffer_trials: 1000, batch_trials: 5, update_every: 400, updates: 8}
