experiment:
  method: ep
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
