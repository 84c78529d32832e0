# PEARL on every family: the original defaults (katerakelly/oyster configs/default.py, launch_experiment.py).
# Context rows are (s, a, r, s'): the families vary the dynamics (oyster's use_next_obs_in_context).
method:
  latent_dim: 5
  encoder_hidden: [200, 200, 200]
  context_size: 64
  kl_weight: 0.1
  use_next_obs: true
  episodes_per_trial: 1
presets:
  paper:
    # oyster's actor and critics: three hidden layers of net_size=300.
    agent: {net_arch: [300, 300, 300]}
  cpu:
    # Speed on one core: a 16-transition context and a two-layer 32-unit encoder (every SAC update runs
    # the encoder twice over batch x (context + 1) rows). The agent keeps the family's networks.
    method: {context_size: 16, encoder_hidden: [32, 32]}
