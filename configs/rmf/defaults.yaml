# RMF-RL on every family: the original defaults (twni2016/pomdp-baselines configs/meta/*/rnn.yml, GRU variant).
method:
  window_length: 64
  hidden_size: 128
  action_embedding: 16
  reward_embedding: 16
  obs_embedding: 32
  episodes_per_trial: 2
presets:
  paper:
    # pomdp-baselines' actor and critic heads (policy_layers / dqn_layers).
    agent: {net_arch: [128, 128, 128]}
  cpu:
    # Speed on one core: 8-step windows, a 32-unit GRU and halved embeddings (every SAC update unrolls
    # five GRUs over batch x window steps; about 3x plain SAC's time per step). The agent keeps the
    # family's networks.
    method: {window_length: 8, hidden_size: 32, action_embedding: 8, reward_embedding: 8, obs_embedding: 16}
