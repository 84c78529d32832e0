# CartPole (push force, pole half-length): budgets and the agent settings every method shares.
# paper: Appendix M (500k transitions in total). cpu: a few minutes on 2 cores.
agents:
  sac: {learning_rate: 0.0003, gamma: 0.99}
  ppo: {learning_rate: 0.0003, gamma: 0.99, n_envs: 4, n_steps: 256, batch_size: 64}
presets:
  paper:
    experiment: {total_steps: 500000, eval_every: 25000, checkpoint_every: 25000, eval_episodes: 10}
  cpu:
    agents:
      sac: {buffer_size: 50000}
    experiment: {total_steps: 30000, eval_every: 10000, checkpoint_every: 5000, eval_episodes: 10}
