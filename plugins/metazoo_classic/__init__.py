"""Classic-control task families: CartPole and Pendulum with varied dynamics (paper Table 12)."""
