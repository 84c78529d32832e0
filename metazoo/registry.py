"""The registry of components, filled by the plugins' registration hooks.

Rules: a name is registered once (a second registration names both plugins); a class must derive
from its kind's base (the error says which); an unknown name lists the valid ones and the closest.
"""

from __future__ import annotations

import difflib
from dataclasses import dataclass, field
from typing import Any

from metazoo.errors import RegistryError
from metazoo.interfaces import COMPONENT_KINDS, Component

KIND_LABELS = {
    "task_sampler": "family",
    "encoder": "encoder",
    "arm": "ARM",
    "agent": "agent",
    "method": "method",
    "command": "command",
}


@dataclass(frozen=True)
class Entry:
    """A registered object and where it came from."""

    name: str
    obj: Any
    plugin: str
    version: str


@dataclass
class Registry:
    entries: dict[str, dict[str, Entry]] = field(
        default_factory=lambda: {kind: {} for kind in KIND_LABELS}
    )
    config_roots: list[tuple[str, Any]] = field(default_factory=list)

    def add(self, kind: str, obj: Any, name: str | None = None, *, plugin: str, version: str) -> None:
        base = COMPONENT_KINDS.get(kind)
        label = KIND_LABELS[kind]
        if base is not None:
            if not (isinstance(obj, type) and issubclass(obj, base)):
                shown = obj.__name__ if isinstance(obj, type) else repr(obj)
                raise RegistryError(
                    f"plugin {plugin!r} registered {shown} as a {label}, but a {label} must be a "
                    f"class that inherits from metazoo.{base.__name__}"
                )
            name = name or obj.name
        if not name:
            raise RegistryError(f"plugin {plugin!r} registered a {label} without a name; set its `name`")
        if base is not None and obj.name != name:
            obj.name = name
        existing = self.entries[kind].get(name)
        if existing is not None:
            raise RegistryError(
                f"{label} {name!r} is registered twice: by plugin {existing.plugin!r} and by plugin "
                f"{plugin!r}; disable one with METAZOO_DISABLE_PLUGINS"
            )
        self.entries[kind][name] = Entry(name, obj, plugin, version)

    def entry(self, kind: str, name: str) -> Entry:
        table = self.entries[kind]
        if name in table:
            return table[name]
        label = KIND_LABELS[kind]
        valid = ", ".join(sorted(table)) or "none registered"
        close = difflib.get_close_matches(name, list(table), n=1, cutoff=0.5)
        hint = f"did you mean {close[0]!r}? " if close else ""
        plural = "families" if label == "family" else f"{label}s"
        raise RegistryError(f"unknown {label} {name!r}; {hint}valid {plural}: {valid}")

    def get(self, kind: str, name: str) -> Any:
        return self.entry(kind, name).obj

    def names(self, kind: str) -> list[str]:
        return sorted(self.entries[kind])

    def provenance(self, kind: str, name: str) -> dict[str, str]:
        entry = self.entry(kind, name)
        return {"name": name, "plugin": entry.plugin, "version": entry.version}


__all__ = ["Component", "Entry", "Registry", "KIND_LABELS"]
