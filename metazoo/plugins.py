"""Building the plugin manager and the registry. The only module that calls ``pm.hook``.

Plugins are the entry points of group ``metazoo``, built-in ones included. Environment switches:

- ``METAZOO_DISABLE_PLUGINS=a,b``: skip the entry points named ``a`` and ``b``;
- ``METAZOO_PLUGINS=a,b``: load only these entry points (plus plugins registered in code).

A plugin that fails to import is reported in a warning naming it, and everything else keeps working.
"""

from __future__ import annotations

import functools
import importlib.metadata
import os
import warnings
from dataclasses import dataclass, field
from typing import Any

import pluggy

from metazoo import hookspecs
from metazoo.errors import PluginError
from metazoo.registry import Registry

REGISTRATION_HOOKS = {
    "register_task_samplers": "task_sampler",
    "register_encoders": "encoder",
    "register_arms": "arm",
    "register_agents": "agent",
    "register_methods": "method",
    "register_commands": "command",
}


class PluginImportWarning(UserWarning):
    """A plugin could not be imported; it is skipped."""


@dataclass
class PluginInfo:
    name: str
    version: str
    module: str
    error: str | None = None


@dataclass
class State:
    pm: pluggy.PluginManager
    registry: Registry
    plugins: dict[str, PluginInfo] = field(default_factory=dict)


_extra_plugins: list[tuple[Any, str, str]] = []


def _split_env(var: str) -> set[str]:
    return {p.strip() for p in os.environ.get(var, "").split(",") if p.strip()}


def _load_entry_points(pm: pluggy.PluginManager, plugins: dict[str, PluginInfo]) -> None:
    disabled = _split_env("METAZOO_DISABLE_PLUGINS")
    only = _split_env("METAZOO_PLUGINS")
    for ep in importlib.metadata.entry_points(group=hookspecs.PROJECT):
        if ep.name in disabled or (only and ep.name not in only) or pm.has_plugin(ep.name):
            continue
        version = ep.dist.version if ep.dist is not None else "unknown"
        info = PluginInfo(ep.name, version, ep.value)
        try:
            module = ep.load()
        except Exception as exc:  # a broken plugin must not take metazoo down with it
            info.error = f"{type(exc).__name__}: {exc}"
            warnings.warn(
                f"metazoo plugin {ep.name!r} ({ep.value}) failed to import and is skipped: {info.error}",
                PluginImportWarning,
                stacklevel=3,
            )
            plugins[ep.name] = info
            continue
        pm.register(module, name=ep.name)
        plugins[ep.name] = info


def _build() -> State:
    pm = pluggy.PluginManager(hookspecs.PROJECT)
    pm.add_hookspecs(hookspecs)
    plugins: dict[str, PluginInfo] = {}
    _load_entry_points(pm, plugins)
    for obj, name, version in _extra_plugins:
        if not pm.has_plugin(name):
            pm.register(obj, name=name)
        plugins[name] = PluginInfo(name, version, getattr(obj, "__name__", repr(obj)))
    try:
        pm.check_pending()
    except pluggy.PluginValidationError as exc:
        raise PluginError(
            f"plugin {exc.plugin_name!r} implements a hook metazoo does not define: {exc}; "
            "check the hook's spelling against docs/hooks.md"
        ) from None
    registry = Registry()
    for hook_name, kind in REGISTRATION_HOOKS.items():
        for impl in getattr(pm.hook, hook_name).get_hookimpls():
            version = plugins[impl.plugin_name].version if impl.plugin_name in plugins else "unknown"
            register = functools.partial(registry.add, kind, plugin=impl.plugin_name, version=version)
            impl.function(register=register)
    for impl in pm.hook.register_config_roots.get_hookimpls():
        impl.function(register=lambda path, _p=impl.plugin_name: registry.config_roots.append((_p, path)))
    return State(pm, registry, plugins)


@functools.lru_cache(maxsize=1)
def state() -> State:
    """The plugin manager, registry and plugin list, built on first use."""
    return _build()


def registry() -> Registry:
    return state().registry


def plugin_infos() -> dict[str, PluginInfo]:
    return state().plugins


def tune_search_space(method: str, agent: str, family: str, space: dict[str, list[Any]]) -> list[tuple[str, Any]]:
    """Each plugin's answer to the ``tune_search_space`` hook, as (plugin name, returned axes)."""
    out = []
    for impl in state().pm.hook.tune_search_space.get_hookimpls():
        kwargs = {"method": method, "agent": agent, "family": family, "space": {k: list(v) for k, v in space.items()}}
        axes = impl.function(**{k: v for k, v in kwargs.items() if k in impl.argnames})
        if axes is not None:
            out.append((impl.plugin_name, axes))
    return out


def register_plugin(obj: Any, name: str, version: str = "0") -> None:
    """Register a plugin object from code (tests, notebooks); takes effect on the next lookup."""
    _extra_plugins.append((obj, name, version))
    reset()


def unregister_plugin(name: str) -> None:
    _extra_plugins[:] = [p for p in _extra_plugins if p[1] != name]
    reset()


def reset() -> None:
    """Forget the built state, so the next lookup loads the plugins again."""
    state.cache_clear()
