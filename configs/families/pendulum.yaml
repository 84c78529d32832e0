# Pendulum (mass, length): budgets and the agent settings every method shares on this family.
# paper: Appendix M (500k transitions in total). cpu: a few minutes on 2 cores.
agents:
  sac: {learning_rate: 0.0003, gamma: 0.99}
  ppo: {learning_rate: 0.0003, gamma: 0.99, n_envs: 4, n_steps: 512, batch_size: 64}
presets:
  paper:
    experiment: {total_steps: 500000, eval_every: 25000, checkpoint_every: 25000, eval_episodes: 10}
  cpu:
    agents:
      sac: {buffer_size: 50000}
      # PPO does not learn Pendulum in 30k transitions (train return -1046 to -1113, 3 seeds). RL Zoo3's
      # tuned Pendulum-v1 settings (gamma 0.9, learning rate 1e-3, 1024 steps per env) reach -148 / -134 on
      # the training tasks at 100k / 200k; SB3's defaults above need 300k for -142 (benchmarks/measurements/
      # ppo-budget-pendulum.md).
      ppo:
        gamma: 0.9
        learning_rate: 0.001
        n_steps: 1024
        experiment: {total_steps: 200000, eval_every: 50000, checkpoint_every: 25000}
    experiment: {total_steps: 30000, eval_every: 10000, checkpoint_every: 5000, eval_episodes: 10}
