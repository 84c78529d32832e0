experiment:
  method: none
  agent: sac
  family: pendulum
  preset: cpu
  seed: 14
  total_steps: 30000
  eval_episodes: 10
  eval_every: 10000
  checkpoint_every: 5000
  torch_threads: 1
method: {}
agent:
  learning_rate: 0.0003
  gamma: 0.99
  n_envs: 1
  net_arch:
  - 64
  - 64
  activation: relu
  adam_impl: fused
  buffer_size: 50000
  batch_size: 256
  learning_starts: 1000
  tau: 0.005
  train_freq: 1
  gradient_steps: 1
  ent_coef: auto
  save_replay_buffer: true
family:
  start: anywhere
