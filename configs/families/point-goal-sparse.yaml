# Point-goal-sparse (PEARL's reward: 1 - distance within 0.2 of the goal, else 0): budgets and the agent settings every method shares.
# paper: no paper gives a budget for this family; 200k transitions (10k episodes of 20 steps) is metazoo's
# choice. cpu: 20k transitions, plain SAC in about 1-2 minutes on 2 unloaded cores (docs/families.md).
agents:
  sac: {learning_rate: 0.0003, gamma: 0.99}
  ppo: {learning_rate: 0.0003, gamma: 0.99, n_envs: 4, n_steps: 256, batch_size: 64}
presets:
  paper:
    experiment: {total_steps: 200000, eval_every: 10000, checkpoint_every: 10000, eval_episodes: 20}
  cpu:
    agents:
      sac: {buffer_size: 50000}
    experiment: {total_steps: 20000, eval_every: 5000, checkpoint_every: 5000, eval_episodes: 20}
