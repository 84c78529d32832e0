experiment:
  method: none
  agent: sac
  family: halfcheetah-volume
  preset: cpu
  seed: 8
  total_steps: 150000
  eval_episodes: 4
  eval_every: 10000
  checkpoint_every: 25000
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
  buffer_size: 150000
  batch_size: 256
  learning_starts: 1000
  tau: 0.005
  train_freq: 1
  gradient_steps: 1
  ent_coef: auto
  save_replay_buffer: true
family:
  ctrl_cost: 0.05
  reset_noise: 0.1
  horizon: 1000
