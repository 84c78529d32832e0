# VariBAD on every family (Zintgraf et al., 2020; lmzintgraf/varibad MuJoCo configs). The families vary the
# dynamics or the reward, so the belief is 10-d and both decoders are used (DESIGN §12).
# Budgets: configs/families/<family>.yaml.
method:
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
