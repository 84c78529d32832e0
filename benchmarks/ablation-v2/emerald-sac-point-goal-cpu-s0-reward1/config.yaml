experiment:
  method: emerald
  agent: sac
  family: point-goal
  preset: cpu
  seed: 0
  total_steps: 10000
  eval_episodes: 20
  eval_every: 5000
  checkpoint_every: 5000
  torch_threads: 1
method:
  latent_dim: 8
  context_dim: 4
  hidden_dim: 32
  reward_hidden_dim: 32
  psi_layers: 3
  tau_layers: 3
  history_length: 20
  learning_rate: 0.001
  weight_decay: 1.0e-05
  transition_weight: 1.0
  reward_weight: 1.0
  beta: 0.01
  c_d: 0.1
  offline_steps: 3000
  offline_tasks: 21
  epochs: 50
  batch_size: 256
  max_minutes: 0.0
  task_aware: true
  train_encoder: true
  regulariser: pairwise
  context: task
  context_groups: 8
  target: online
  mix_tasks: true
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
  buffer_size: 50000
  batch_size: 256
  learning_starts: 1000
  tau: 0.005
  train_freq: 1
  gradient_steps: 1
  ent_coef: auto
  save_replay_buffer: true
family:
  horizon: 20
  max_speed: 0.1
