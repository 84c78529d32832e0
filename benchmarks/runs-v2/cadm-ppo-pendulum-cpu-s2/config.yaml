experiment:
  method: cadm
  agent: ppo
  family: pendulum
  preset: cpu
  seed: 2
  total_steps: 200000
  eval_episodes: 10
  eval_every: 50000
  checkpoint_every: 25000
  torch_threads: 1
method:
  context_dim: 10
  context_hidden:
  - 256
  - 128
  - 64
  history_length: 10
  future_length: 10
  back_coeff: 0.5
  dynamics_hidden:
  - 128
  - 128
  - 128
  - 128
  ensemble_size: 2
  probabilistic: true
  dynamics_weight_decays:
  - 2.5e-05
  - 5.0e-05
  - 7.5e-05
  - 7.5e-05
  - 0.0001
  context_weight_decays:
  - 2.5e-05
  - 5.0e-05
  - 7.5e-05
  - 7.5e-05
  learning_rate: 0.0005
  batch_size: 128
  offline_steps: 5000
  offline_tasks: 0
  epochs: 10
  max_minutes: 0.0
  episodes_per_trial: 1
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
