# goal-1d: budgets of the presets and agent settings every method shares on this family.
agents:
  sac: {learning_starts: 500, batch_size: 128}
  ppo: {n_envs: 4, n_steps: 128, batch_size: 64}
presets:
  cpu:
    experiment: {total_steps: 6000, eval_every: 2000, checkpoint_every: 2000, eval_episodes: 5}
  paper:
    experiment: {total_steps: 100000, eval_every: 10000, checkpoint_every: 10000, eval_episodes: 10}
