experiment:
  method: vi-hn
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
  updates: 2
  policy_input: standardised
  task_embed_dim: 8
  hyper_layers: []
  task_aware: true
  blind_input: zeros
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
