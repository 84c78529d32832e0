"""Resolving an experiment: names -> components, YAML layers -> validated configs, in one pass.

Nothing is built or written until every section validated, so bad input leaves nothing behind.
"""

from __future__ import annotations

import argparse
import hashlib
import json
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

from metazoo import plugins
from metazoo.config import (
    SECTIONS,
    ComponentConfig,
    ExperimentSettings,
    apply_overrides,
    check_sections,
    deep_merge,
    layer_of,
    read_yaml,
    validate_section,
)
from metazoo.errors import ConfigError, IncompatibleError
from metazoo.interfaces import ActionKind, Agent, AgentInfo, Method, TaskSampler, TaskSets


def config_roots() -> list[Path]:
    """Folders of YAML defaults: metazoo's own ``configs/``, then those plugins registered."""
    roots = [Path(str(resources.files("metazoo.configs")))]
    roots += [Path(p) for _, p in plugins.registry().config_roots]
    return roots


@dataclass
class Experiment:
    """A validated experiment: settings, component classes and their configs."""

    settings: ExperimentSettings
    method_cls: type[Method]
    agent_cls: type[Agent]
    family_cls: type[TaskSampler]
    method: ComponentConfig
    agent: ComponentConfig
    family: ComponentConfig
    sources: list[str]
    overrides: tuple[str, ...] = ()
    """The ``--set`` overrides as given, in order: with ``config_file``, what makes a run a variant of its preset."""
    config_file: str | None = None

    @property
    def action_kind(self) -> ActionKind:
        return choose_action_kind(self.family_cls, self.agent_cls)

    def to_dict(self) -> dict[str, Any]:
        return {
            "experiment": self.settings.model_dump(mode="json"),
            "method": self.method.model_dump(mode="json"),
            "agent": self.agent.model_dump(mode="json"),
            "family": self.family.model_dump(mode="json"),
        }


def choose_action_kind(family_cls: type[TaskSampler], agent_cls: type[Agent]) -> ActionKind:
    """The family's first action kind the agent supports (CartPole: discrete for PPO, continuous for SAC)."""
    for kind in family_cls.action_kinds:
        if kind in agent_cls.action_kinds:
            return kind
    raise IncompatibleError(
        f"agent {agent_cls.name!r} needs {' or '.join(agent_cls.action_kinds)} actions, but family "
        f"{family_cls.name!r} offers only {' and '.join(family_cls.action_kinds)}; pick another agent or family"
    )


#: A method's defaults for every family, read between the family's file and the method's file for it.
METHOD_DEFAULTS = "defaults.yaml"


def defaults_layers(method: str, agent: str, family: str, preset: str) -> tuple[dict[str, Any], list[str]]:
    """The merged YAML defaults for (method, agent, family, preset) and the files they came from.

    Lowest first: ``families/<family>.yaml``, ``<method>/defaults.yaml`` (the method on any family, e.g. its
    ``cpu`` preset's smaller networks), ``<method>/<family>.yaml``; per config root, in registration order.
    """
    merged: dict[str, Any] = {}
    sources: list[str] = []
    presets_seen: set[str] = set()
    for root in config_roots():
        for path in (root / "families" / f"{family}.yaml", root / method / METHOD_DEFAULTS,
                     root / method / f"{family}.yaml"):
            if path.is_file():
                data = read_yaml(path)
                presets_seen |= set(data.get("presets") or {})
                merged = deep_merge(merged, layer_of(data, agent=agent, preset=preset, source=str(path)))
                sources.append(str(path))
    if presets_seen and preset not in presets_seen:
        raise ConfigError(
            f"unknown preset {preset!r} for {method} on {family}; valid presets: {', '.join(sorted(presets_seen))}"
        )
    return merged, sources


def add_experiment_arguments(parser: argparse.ArgumentParser) -> None:
    """The options that choose an experiment (``resolve``'s arguments), for every command that takes one."""
    parser.add_argument("--method", help="method plugin (default: emerald)")
    parser.add_argument("--agent", help="agent plugin: ppo or sac (default: sac)")
    parser.add_argument("--family", help="task family (default: pendulum)")
    parser.add_argument("--preset", help="budget preset: cpu (minutes) or paper (default: cpu)")
    parser.add_argument("--seed", type=int, help="seed (default: 0)")
    parser.add_argument("--config", help="YAML file of experiment/method/agent/family sections")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="SECTION.KEY=VALUE",
                        help="override one setting, e.g. --set agent.learning_rate=1e-4 (repeatable)")


def resolve(
    *,
    method: str | None = None,
    agent: str | None = None,
    family: str | None = None,
    preset: str | None = None,
    seed: int | None = None,
    config_file: str | Path | None = None,
    overrides: list[str] | tuple[str, ...] = (),
) -> Experiment:
    """Validate an experiment. Explicit arguments beat the config file, which beats the defaults.

    The config file nests like a defaults file (``agents.<agent>``, ``presets.<preset>``); its parts for
    the chosen agent and preset apply, then the ``--set`` overrides.
    """
    raw: dict[str, Any] = {}
    if config_file is not None:
        raw = read_yaml(Path(config_file))
        check_sections(raw, str(config_file))
    explicit = {key: value for key, value in (("method", method), ("agent", agent), ("family", family),
                                              ("preset", preset), ("seed", seed)) if value is not None}

    def head_of(data: dict[str, Any]) -> tuple[dict[str, Any], ExperimentSettings]:
        chosen = dict(data.get("experiment") or {}) | explicit
        return chosen, validate_section("experiment", ExperimentSettings, chosen)  # type: ignore[return-value]

    _, first = head_of(apply_overrides({k: v for k, v in raw.items() if k in SECTIONS}, overrides))
    user = apply_overrides(layer_of(raw, agent=first.agent, preset=first.preset, source=str(config_file)),
                           overrides)
    chosen, head = head_of(user)
    registry = plugins.registry()
    method_cls = registry.get("method", head.method)
    agent_cls = registry.get("agent", head.agent)
    family_cls = registry.get("task_sampler", head.family)
    if method_cls.agents is not None and agent_cls.name not in method_cls.agents:
        raise IncompatibleError(
            f"method {method_cls.name!r} works with agents {', '.join(method_cls.agents)}, not {agent_cls.name!r}"
        )
    choose_action_kind(family_cls, agent_cls)
    defaults, sources = defaults_layers(head.method, head.agent, head.family, head.preset)
    data = deep_merge(defaults, {k: v for k, v in user.items() if k in SECTIONS})
    data["experiment"] = deep_merge(data.get("experiment") or {}, chosen)
    files = sources + ([str(config_file)] if config_file else [])
    settings = validate_section("experiment", ExperimentSettings, data.get("experiment"), files)
    method_config = validate_section("method", method_cls.config_model, data.get("method"), files)
    method_cls.check_agent(method_config, AgentInfo.of(agent_cls))
    return Experiment(
        settings=settings,  # type: ignore[arg-type]
        method_cls=method_cls,
        agent_cls=agent_cls,
        family_cls=family_cls,
        method=method_config,  # type: ignore[arg-type]
        agent=validate_section("agent", agent_cls.config_model, data.get("agent"), files),  # type: ignore[arg-type]
        family=validate_section("family", family_cls.config_model, data.get("family"), files),  # type: ignore[arg-type]
        sources=files,
        overrides=tuple(overrides),
        config_file=str(config_file) if config_file else None,
    )


def task_set_hashes(sets: TaskSets) -> dict[str, str]:
    """A short stable hash of every task set, recorded in each run."""
    out = {}
    for regime, dists in sets.items():
        payload = json.dumps([d.model_dump(mode="json") for d in dists], sort_keys=True)
        out[regime] = hashlib.sha256(payload.encode()).hexdigest()[:16]
    return out
