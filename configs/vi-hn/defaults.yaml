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
    # fewer trials per VAE batch and rarer updates keep a 30k-step run within minutes on one core
    method: {buffer_trials: 1000, batch_trials: 5, update_every: 400}
