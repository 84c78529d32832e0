experiment:
  method: vi-hn
  agent: ppo
  family: pendulum
  preset: cpu
  seed: 1
  total_steps: 200000
  eval_episodes: 10
  eval_every: 50000
  checkpoint_every: 25000
  torch_threads: 1
method:
  episodes_per_trial: 2
  latent_dim: 10
  hidden_size: 128
  action_embed: 16
  state_embed: 32
  reward_embed: 16
  decode_reward: true
  decode_state: true
  decoder_layers:
  - 64
  - 32
  reward_weight: 1.0
  state_weight: 1.0
  kl_weight: 0.1
  learning_rate: 0.001
  buffer_trials: 1000
  batch_trials: 5
  subsample_elbos: 50
  subsample_decodes: 50
  update_every: 400
  updates: 1
  task_embed_dim: 25
  hyper_layers: []
  task_aware: false
  blind_input: clock
agent:
  learning_rate: 0.001
  gamma: 0.9
  n_envs: 4
  net_arch:
  - 64
  - 64
  activation: tanh
  adam_impl: fused
  n_steps: 1024
  batch_size: 64
  n_epochs: 10
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  normalize_advantage: true
family:
  start: anywhere
