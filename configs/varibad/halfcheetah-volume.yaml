# VariBAD on HalfCheetah: a trial is 2 x 1000 steps, so one VAE step (a GRU over 5 trials) costs 5x what it
# costs on Pendulum. 2 VAE steps every 400 env steps give 750 in a 150k cpu-preset run, the budget the
# defaults give a 30k Pendulum run (600), at 0.82x raw SB3's speed instead of 0.52x with 8 (alternating
# throughput, halfcheetah-direction; benchmarks/measurements/throughput-halfcheetah-direction-sac.md).
presets:
  cpu:
    method: {updates: 2}
