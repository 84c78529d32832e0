# EMERALD on any family, read before configs/emerald/<family>.yaml: the model's own defaults are the
# paper's Tables 10 and 11 (Pendulum column); this file gives every family, a new one included, the
# budgets of both presets, so that no family falls back to the paper's offline budget under `cpu`.
# paper: Appendix M's 50k random-policy transitions; 3000 epochs as for Pendulum (Table 11).
# cpu: 5k transitions and 30 epochs (~600 ARM updates), with a 10x ARM learning rate to compensate,
# as the per-family cpu presets do.
presets:
  paper:
    method: {offline_steps: 50000, epochs: 3000}
  cpu:
    method: {offline_steps: 5000, epochs: 30, learning_rate: 0.001}
