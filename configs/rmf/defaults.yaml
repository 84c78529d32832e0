# RMF-RL on every family: the original defaults (twni2016/pomdp-baselines configs/meta/*/rnn.yml, GRU variant).
# SAC carries each GRU's state through the whole trial while acting and learns from sampled chunks of trials
# (sequence_length steps, after burn_in steps that refresh the stored state); PPO reads a window of the trial.
method:
  window_length: 64
  sequence_length: 64
  burn_in: 8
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
    # Speed on one core: a 32-unit GRU and halved embeddings. SAC's memory is the whole trial (the carried
    # state), trained over 16-step chunks after a 4-step burn-in; PPO reads 8-step windows. The agent keeps
    # the family's networks.
    method: {window_length: 8, sequence_length: 8, burn_in: 0, hidden_size: 32, action_embedding: 8,
             reward_embedding: 8, obs_embedding: 16}
