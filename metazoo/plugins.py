"""Building the plugin manager and the registry. The only module that calls ``pm.hook``.

Plugins are the entry points of group ``metazoo``, built-in ones included. Environment switches:

- ``METAZOO_DISABLE_PLUGINS=a,b``: skip the entry points named ``a`` and ``b``;
- ``METAZOO_PLUGINS=a,b``: load only these entry points (plus plugins registered in code).

Plugins registered in code (``register_plugin``: tests, notebooks) are loaded first, and an installed
entry point that is the same module is skipped, so a plugin under test may also be pip-installed.

Nothing a plugin does wrong takes metazoo down: a plugin that fails to import, a hook name that
metazoo does not define (with the closest valid one), a name registered a second time (the first
registration is kept; one registered in code silently shadows an installed one) and a registration
the registry refuses are each reported in a one-line warning naming the plugin, listed by
``metazoo plugins``, and everything else keeps working.
"""

from __future__ import annotations

import difflib
import functools
import importlib.metadata
import os
import warnings
from dataclasses import dataclass, field
from typing import Any

import pluggy

from metazoo import hookspecs
from metazoo.errors import RegistryError
from metazoo.registry import KIND_LABELS, Registry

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


class PluginHookWarning(UserWarning):
    """A plugin implements a hook metazoo does not define (a misspelling, say); that function is ignored."""


class PluginRegistrationWarning(UserWarning):
    """A plugin registered a name that is taken, or an object the registry refuses; it is skipped."""


@dataclass
class PluginInfo:
    """A loaded (or failed) plugin: entry-point name, distribution version, module, what went wrong."""

    name: str
    version: str
    module: str
    error: str | None = None
    problems: list[str] = field(default_factory=list)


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
        if pm.is_registered(module):
            continue  # the same module, registered in code first (a plugin under test)
        pm.register(module, name=ep.name)
        plugins[ep.name] = info


def _problem(plugins: dict[str, PluginInfo], plugin: str, text: str, category: type[Warning]) -> None:
    """Warn about a plugin's mistake in one line and remember it for ``metazoo plugins``."""
    if plugin in plugins:
        plugins[plugin].problems.append(text)
    warnings.warn(f"metazoo plugin {plugin!r}: {text}", category, stacklevel=4)


def _check_hook_names(pm: pluggy.PluginManager, plugins: dict[str, PluginInfo]) -> None:
    """Warn about every hook implementation that matches no hookspec (pluggy's ``check_pending``, gently)."""
    callers = {name: caller for name, caller in vars(pm.hook).items() if not name.startswith("_")}
    valid = sorted(name for name, caller in callers.items() if caller.has_spec())
    for name, caller in callers.items():
        if caller.has_spec():
            continue
        for impl in caller.get_hookimpls():
            if impl.optionalhook:
                continue
            close = difflib.get_close_matches(name, valid, n=1, cutoff=0.5)
            hint = f"did you mean {close[0]!r}? " if close else ""
            _problem(plugins, impl.plugin_name, f"implements {name!r}, which is not a metazoo hook; {hint}it is "
                     "ignored (the hooks are listed in docs/hooks.md)", PluginHookWarning)


def _registrar(registry: Registry, plugins: dict[str, PluginInfo], kind: str, plugin: str,
               in_code: set[str]) -> Any:
    """The ``register`` callable one plugin's registration hook receives for ``kind``."""
    version = plugins[plugin].version if plugin in plugins else "unknown"

    def register(obj: Any, name: str | None = None) -> None:
        key = name or getattr(obj, "name", None)
        existing = registry.entries[kind].get(key) if key else None
        if existing is not None:
            if existing.plugin not in in_code or plugin in in_code:
                _problem(plugins, plugin, f"registers {KIND_LABELS[kind]} {key!r}, which plugin {existing.plugin!r} "
                         "registered first; the first is kept (disable one with METAZOO_DISABLE_PLUGINS)",
                         PluginRegistrationWarning)
            return
        try:
            registry.add(kind, obj, name, plugin=plugin, version=version)
        except RegistryError as exc:
            _problem(plugins, plugin, f"{exc}; it is skipped", PluginRegistrationWarning)

    return register


def _build() -> State:
    pm = pluggy.PluginManager(hookspecs.PROJECT)
    pm.add_hookspecs(hookspecs)
    plugins: dict[str, PluginInfo] = {}
    for obj, name, version in _extra_plugins:
        if not pm.has_plugin(name) and not pm.is_registered(obj):
            pm.register(obj, name=name)
        plugins[name] = PluginInfo(name, version, getattr(obj, "__name__", repr(obj)))
    in_code = set(plugins)
    _load_entry_points(pm, plugins)
    _check_hook_names(pm, plugins)
    registry = Registry()
    for hook_name, kind in REGISTRATION_HOOKS.items():
        for impl in getattr(pm.hook, hook_name).get_hookimpls():
            impl.function(register=_registrar(registry, plugins, kind, impl.plugin_name, in_code))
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
