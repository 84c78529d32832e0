# Meta-World ML1 pick-place: budgets and the agent settings every method shares on this family.
# paper: the paper states no budget for Meta-World; 5M transitions as for HalfCheetah (App. M).
# cpu: minutes on 2 cores (5 evaluation episodes per split, each on another goal).
agents:
  sac: {learning_rate: 0.0003, gamma: 0.99}
  ppo: {learning_rate: 0.0003, gamma: 0.99, n_envs: 4, n_steps: 500, batch_size: 250}
presets:
  paper:
    experiment: {total_steps: 5000000, eval_every: 250000, checkpoint_every: 250000, eval_episodes: 10}
    agents:
      sac: {learning_starts: 10000}
  cpu:
    agents:
      sac: {buffer_size: 50000}
    experiment: {total_steps: 20000, eval_every: 10000, checkpoint_every: 10000, eval_episodes: 5}
