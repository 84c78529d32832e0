"""The hook markers and every hook a metazoo plugin may implement.

Each registration hook receives a ``register`` callable and nothing else; a plugin implements the
hooks it needs::

    from metazoo import hookimpl

    @hookimpl
    def register_methods(register):
        register(MyMethod)              # name taken from MyMethod.name

Hooks take keyword arguments only, so new optional arguments can be added without breaking plugins.
"""

from __future__ import annotations

from typing import Any, Protocol

import pluggy

PROJECT = "metazoo"

hookspec = pluggy.HookspecMarker(PROJECT)
hookimpl = pluggy.HookimplMarker(PROJECT)


class Register(Protocol):
    def __call__(self, obj: Any, name: str | None = None) -> None: ...


@hookspec
def register_task_samplers(register: Register) -> None:
    """Register TaskSampler subclasses (task families) by name."""


@hookspec
def register_encoders(register: Register) -> None:
    """Register Encoder subclasses (history -> task embedding) by name."""


@hookspec
def register_arms(register: Register) -> None:
    """Register ARM subclasses (abstract representation models) by name."""


@hookspec
def register_agents(register: Register) -> None:
    """Register Agent subclasses (RL learners) by name."""


@hookspec
def register_methods(register: Register) -> None:
    """Register Method subclasses (meta-RL recipes) by name."""


@hookspec
def register_commands(register: Register) -> None:
    """Register CLI commands: ``register(fn, name)`` where ``fn(subparsers)`` adds an argparse parser.

    The parser's ``func`` default is called with the parsed namespace and returns an exit code.
    """


@hookspec
def tune_search_space(
    method: str, agent: str, family: str, space: dict[str, list[Any]]
) -> dict[str, list[Any]] | None:
    """Extra axes for ``metazoo tune --space extended``: ``{"method.key": [v1, v2, ...]}``.

    ``space`` is the shared grid (a copy; the paper's Appendix N: ``agent.gamma`` and
    ``agent.learning_rate``). Return new axes for the (method, agent, family) at hand, or ``None``;
    the shared axes cannot be replaced, so every method keeps the same grid by default.
    """


@hookspec
def register_config_roots(register: Register) -> None:
    """Register folders of YAML defaults laid out like metazoo's ``configs/``.

    ``register(path)``: ``path/families/<family>.yaml`` and ``path/<method>/<family>.yaml`` are
    read as defaults layers, exactly like the built-in ones.
    """
