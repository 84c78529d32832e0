# Point-goal-sparse (PEARL's reward: 1 - distance within 0.2 of the goal, else 0): budgets and the agent settings every method shares.
# paper: no paper gives a budget for this family; 200k transitions (10k episodes of 20 steps) is metazoo's
# choice. cpu: 10k transitions, about 2-3 CPU-minutes of plain SAC (~60 SAC steps per CPU-second measured on
# a shared 2-core machine); at 5k steps plain SAC is at the task-blind optimum and the oracle far above it.
agents:
  sac: {learning_rate: 0.0003, gamma: 0.99}
  ppo: {learning_rate: 0.0003, gamma: 0.99, n_envs: 4, n_steps: 256, batch_size: 64}
presets:
  paper:
    experiment: {total_steps: 200000, eval_every: 10000, checkpoint_every: 10000, eval_episodes: 20}
  cpu:
    agents:
      sac: {buffer_size: 50000}
    experiment: {total_steps: 10000, eval_every: 5000, checkpoint_every: 5000, eval_episodes: 20}
