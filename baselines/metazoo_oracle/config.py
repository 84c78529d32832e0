"""Config of the oracle: it has no settings of its own (the parameters it shows come from the family)."""

from metazoo.config import ComponentConfig


class OracleConfig(ComponentConfig):
    """No settings: the state and the current task's parameters, standardised to the training range."""
