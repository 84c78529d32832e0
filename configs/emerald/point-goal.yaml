# EMERALD on point-goal. The paper has no such family: the sizes are Pendulum's (configs/emerald/pendulum.yaml)
# except where the task asks otherwise. The task is a 2-D goal, so z is 4-D; the reward -||s + 0.1 a - g|| is a
# nonlinear function of the abstract state, action and goal, so the reward head is as wide as psi (32, not 8);
# the context is the last 20 transitions (one episode) and every one of the 21 training goals gets offline data.
method:
  latent_dim: 8
  context_dim: 4
  hidden_dim: 32
  reward_hidden_dim: 32
  history_length: 20
  learning_rate: 0.0001
  weight_decay: 0.00001
  beta: 0.01
  offline_tasks: 21
  batch_size: 256
presets:
  paper:
    method: {offline_steps: 50000, epochs: 3000}
  cpu:
    # 3k offline transitions leave 7k of the family's 10k steps to the policy. 150 epochs (~2100 ARM updates,
    # ~25 CPU-s) at Pendulum's cpu learning rate: at 50 epochs (~700 updates) the ARM fits the reward no
    # better than a goal-blind model and z ignores the goal (task SNR 0.31); at 150, SNR 2.5 and another
    # goal's context costs x6 in reward loss (`python -m metazoo_emerald.diagnose --fit --family point-goal
    # --agnostic`; benchmarks/measurements/emerald-arm-probe-point-goal.md).
    method: {offline_steps: 3000, epochs: 150, learning_rate: 0.001}
