# Point-goal (dense reward): budgets and the agent settings every method shares on this family.
# paper: no paper budget exists for this family; 200k transitions, VariBAD's order of magnitude for its point
# robot in env steps per task family once scaled to 20-step episodes. cpu: plain SAC in about 1-2 minutes on 2 cores.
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
