experiment:
  method: none
  agent: ppo
  family: pendulum
  preset: cpu
  seed: 5
  total_steps: 200000
  eval_episodes: 10
  eval_every: 50000
  checkpoint_every: 25000
  torch_threads: 1
method: {}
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
