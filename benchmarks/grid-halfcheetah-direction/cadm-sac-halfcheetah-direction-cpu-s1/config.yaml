experiment:
  method: cadm
  agent: sac
  family: halfcheetah-direction
  preset: cpu
  seed: 1
  total_steps: 150000
  eval_episodes: 4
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
