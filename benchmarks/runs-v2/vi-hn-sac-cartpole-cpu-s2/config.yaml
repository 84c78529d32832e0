experiment:
  method: vi-hn
  agent: sac
  family: cartpole
  preset: cpu
  seed: 2
  total_steps: 30000
  eval_episodes: 10
  eval_every: 10000
  checkpoint_every: 5000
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
  updates: 8
  task_embed_dim: 25
  hyper_layers: []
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
  failure_reward: 0.0
