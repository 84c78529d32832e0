# HalfCheetah (volume): budgets and the agent settings every method shares on this family.
# paper: Appendix M (5M transitions in total, offline data included). cpu: about half an hour a run
# (4 evaluation episodes per test environment: one per task of each of the paired test environments).
agents:
  sac: {learning_rate: 0.0003, gamma: 0.99}
  ppo: {learning_rate: 0.0003, gamma: 0.99, n_envs: 4, n_steps: 512, batch_size: 64}
presets:
  paper:
    experiment: {total_steps: 5000000, eval_every: 100000, checkpoint_every: 100000, eval_episodes: 10}
    agents:
      sac: {learning_starts: 10000}
  cpu:
    # 150k transitions (3% of the paper's): plain SAC learns to run on the volume tasks there (30k is too
    # few for any method); about 30 min for plain SAC on one core. Every transition stays in the buffer.
    agents:
      sac: {buffer_size: 150000}
    experiment: {total_steps: 150000, eval_every: 50000, checkpoint_every: 25000, eval_episodes: 4}
