# PPO-EP on every family: Zhou et al. (2019): 10 probing steps per episode, an 8-d embedding. The probing policy
# and the embedding are pretrained (random-policy data + probe rollouts, all deducted from the budget) and
# frozen; the probing steps of every training episode count against the budget too.
method:
  probe_steps: 10
  embedding_dim: 8
presets:
  paper:
    method: {offline_steps: 20000, probe_iterations: 300, probe_batch: 8}
  cpu:
    # 2000 random transitions + 100 x 4 probes of 10 steps = 6000 env steps before policy learning
    method: {offline_steps: 2000, probe_iterations: 100, probe_batch: 4}
