# Stacked on every family: the policy sees the state and the last K=10 transitions (Lee et al., 2020), the
# window emptied at every episode. The budgets come from configs/families/<family>.yaml.
method:
  history_length: 10
  reset_on: episode
presets:
  paper:
    method: {history_length: 10}
  cpu:
    method: {history_length: 10}   # the window is cheap: the cpu preset keeps K=10
