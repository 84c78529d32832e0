experiment:
  method: ep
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
  probe_steps: 10
  embedding_dim: 8
  probe_hidden:
  - 32
  - 32
  embedding_hidden:
  - 32
  - 32
  model_hidden:
  - 64
  - 64
  reset_after_probe: true
  offline_steps: 2000
  offline_tasks: 0
  probe_iterations: 100
  probe_batch: 4
  prediction_batch: 64
  learning_rate: 0.001
  probe_learning_rate: 0.001
  probe_init_log_std: 0.0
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
