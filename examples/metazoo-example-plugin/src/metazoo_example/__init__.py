"""An example third-party metazoo plugin: the ``context-mean`` method and the ``goal-1d`` family."""

__version__ = "0.1.0"
