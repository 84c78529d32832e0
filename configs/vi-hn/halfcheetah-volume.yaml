# VI-HN on HalfCheetah, cpu preset. VariBAD's VAE as in configs/varibad/halfcheetah-*.yaml (2 VAE steps every
# 400 env steps: 750 in a 150k run). The generated layers cost batch x outputs x inputs x embedding width per
# pass, so the cpu preset narrows the task embedding from the original's 25 to 8: 0.29x raw SB3's speed
# instead of 0.15x (alternating throughput, halfcheetah-direction; about 2.2 h per 150k run on one core).
presets:
  cpu:
    method: {updates: 2, task_embed_dim: 8}
