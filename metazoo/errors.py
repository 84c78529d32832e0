"""The errors metazoo raises on purpose.

Every error here is meant for a person: its message is one line that names the problem and the
fix. The CLI prints it without a traceback and exits non-zero.
"""

from __future__ import annotations


class MetazooError(Exception):
    """Base class of every error metazoo raises for a user to read."""

    exit_code = 2


class ConfigError(MetazooError):
    """An experiment configuration is invalid (unknown key, bad value, malformed YAML)."""


class RegistryError(MetazooError):
    """A component name is unknown, registered twice, or of the wrong type."""


class PluginError(MetazooError):
    """A plugin is broken: it failed to import or implements an unknown hook."""


class RunDirError(MetazooError):
    """A run directory is missing, incomplete or corrupt."""


class IncompatibleError(MetazooError):
    """Components that cannot work together (SAC on a discrete-only family, say)."""


class TrainingDivergedError(MetazooError):
    """A loss became NaN or infinite; the last good checkpoint is kept."""

    exit_code = 3
