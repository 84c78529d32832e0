"""metazoo: a plugin-based meta-reinforcement-learning framework with a zoo of baselines.

What a plugin author needs::

    from metazoo import hookimpl, Method, ComponentConfig

Everything else lives in submodules (``metazoo.envs``, ``metazoo.history``, ``metazoo.apps.testing``).
"""

from metazoo.config import ComponentConfig, ExperimentSettings
from metazoo.errors import (
    ConfigError,
    IncompatibleError,
    MetazooError,
    PluginError,
    RegistryError,
    RunDirError,
    TrainingDivergedError,
)
from metazoo.hookspecs import hookimpl, hookspec
from metazoo.interfaces import (
    ARM,
    Agent,
    AgentInfo,
    Encoder,
    EnvSpec,
    Method,
    PretrainContext,
    Task,
    TaskDistribution,
    TaskEnv,
    TaskSampler,
)

__version__ = "0.1.0"

__all__ = [
    "ARM",
    "Agent",
    "AgentInfo",
    "ComponentConfig",
    "ConfigError",
    "Encoder",
    "EnvSpec",
    "ExperimentSettings",
    "IncompatibleError",
    "MetazooError",
    "Method",
    "PluginError",
    "PretrainContext",
    "RegistryError",
    "RunDirError",
    "Task",
    "TaskDistribution",
    "TaskEnv",
    "TaskSampler",
    "TrainingDivergedError",
    "hookimpl",
    "hookspec",
]
