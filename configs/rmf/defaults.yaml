# RMF-RL on every family: the original defaults (twni2016/pomdp-baselines configs/meta/*/rnn.yml, GRU variant).
# The GRUs' states are carried through the whole trial while acting; learning unrolls them over chunks of
# sequence_length steps of a trial (SAC: sampled, after burn_in steps that refresh the stored state; PPO: the
# rollout cut into pieces).
method:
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
    # Speed on one core: a 32-unit GRU, halved embeddings, 8-step chunks without burn-in (the cost of an
    # unroll grows with its steps). The memory is still the whole trial (the carried state). The agent keeps
    # the family's networks.
    method: {sequence_length: 8, burn_in: 0, hidden_size: 32, action_embedding: 8, reward_embedding: 8,
             obs_embedding: 16}
