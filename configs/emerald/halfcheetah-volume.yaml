# EMERALD on HalfCheetah (volume): the paper's Tables 10 and 11, HalfCheetah (Vol) column.
method:
  latent_dim: 10
  context_dim: 4
  hidden_dim: 128
  reward_hidden_dim: 128
  history_length: 100
  learning_rate: 0.0001
  weight_decay: 0.00001
  beta: 0.01
  # With psi(s') trained by the transition loss, x collapses here (pair spread 0.9, regulariser 0.90 of its
  # ceiling 1, cpu preset); a stop-gradient on the target keeps it spread (13.4; diagnose --fit: 9.3 / 51 on
  # seeds 0 / 1 against 1.0 / 1.9), though not z's task SNR (0.55 / 0.53 against 0.54 / 0.72; docs/methods/emerald.md).
  # --set method.target=online restores the paper's form.
  target: detached
  offline_tasks: 5
  batch_size: 256
presets:
  paper:
    # 5 tasks x 100k random-policy transitions (Table 11 'Samples per Task'), 300 epochs.
    method: {offline_steps: 500000, epochs: 300}
    agent: {learning_rate: 0.0001, gamma: 0.95}
  cpu:
    # 20 epochs over 5k transitions are ~400 ARM updates: at the table's 1e-4 the ARM stays under-trained
    # (as on Pendulum and CartPole), so the cpu preset uses 10x, like theirs.
    method: {offline_steps: 5000, epochs: 20, learning_rate: 0.001}
