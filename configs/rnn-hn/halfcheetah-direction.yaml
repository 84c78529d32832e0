# RNN-HN on HalfCheetah, cpu preset: the generated layers cost batch x outputs x inputs x embedding width per
# pass, so the task embedding narrows from the original's 25 to 8: 0.23x raw SB3's speed instead of 0.14x
# (alternating throughput, halfcheetah-direction; about 2.8 h per 150k run on one core).
presets:
  cpu:
    method: {task_embed_dim: 8}
