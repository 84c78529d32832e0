# VI-HN on Pendulum (Beck et al., 2022; jacooba/hyper): VariBAD's VAE, unchanged, and a hypernetwork.
# Mass and length change the dynamics: a 10-d belief and both decoders (DESIGN §12). Budgets: families/pendulum.yaml.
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
