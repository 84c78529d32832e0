# VI-HN on Pendulum, cpu preset. PPO's budget there is 200k transitions (configs/families/pendulum.yaml), at
# which the defaults' 8 VAE steps every 400 env steps would give 4000, where every 30k-step run gets 600
# (EMERALD's ARM about 600), and would cost about 13 CPU-minutes on one core. One step every 400 env steps
# gives PPO 500 (the original's num_vae_updates=1 on MuJoCo).
presets:
  cpu:
    agents:
      ppo:
        method: {updates: 1}
