"""Config of the plain method: it has no settings of its own."""

from metazoo.config import ComponentConfig


class PlainConfig(ComponentConfig):
    """No settings: plain PPO / SAC on the raw state."""
