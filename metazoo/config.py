"""Configuration: pydantic models, YAML layers and ``--set`` overrides, validated in one pass.

An experiment is four sections, each validated by the model of the component it configures::

    experiment: {method: emerald, agent: sac, family: pendulum, preset: cpu, seed: 0, ...}
    method:     {...}   # the method's config_model
    agent:      {...}   # the agent's config_model
    family:     {...}   # the task sampler's config_model

Layers, lowest first: the models' defaults; ``families/<family>.yaml``; ``<method>/<family>.yaml``
(its ``agents.<agent>`` part too), each file's ``presets.<preset>`` part right after it; the user's
``--config`` file; ``--set key=value`` overrides.
"""

from __future__ import annotations

import copy
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from metazoo.errors import ConfigError


class ComponentConfig(BaseModel):
    """Base of every component's config: unknown keys are errors, every field is described."""

    model_config = ConfigDict(extra="forbid", validate_assignment=True)


class ExperimentSettings(ComponentConfig):
    """What the run is: which components, which budget, how it is evaluated and saved."""

    method: str = Field("emerald", description="Method plugin name (see `metazoo list`).")
    agent: str = Field("sac", description="Agent plugin name: ppo or sac.")
    family: str = Field("pendulum", description="Task family name (see `metazoo list`).")
    preset: str = Field("cpu", description="Named budget preset: 'paper' or 'cpu'.")
    seed: int = Field(0, ge=0, description="Seed of every random number generator in the run.")
    total_steps: int = Field(
        20_000, gt=0, description="Total env transitions, offline pretraining included (paper App. M)."
    )
    eval_episodes: int = Field(
        10, gt=0, description="Episodes per test environment at each evaluation, rounded up so that every task "
        "of the environment gets the same whole number of trials (metazoo.evaluate)."
    )
    eval_every: int = Field(5_000, gt=0, description="Policy steps between periodic evaluations.")
    checkpoint_every: int = Field(5_000, gt=0, description="Policy steps between checkpoints.")
    torch_threads: int = Field(1, gt=0, description="torch intra-op threads (1 is fastest for small nets).")


SECTIONS = ("experiment", "method", "agent", "family")


def deep_merge(base: Mapping[str, Any], update: Mapping[str, Any]) -> dict[str, Any]:
    """A new dict: ``update`` laid over ``base``, recursing into nested mappings."""
    out = copy.deepcopy(dict(base))
    for key, value in update.items():
        if isinstance(value, Mapping) and isinstance(out.get(key), Mapping):
            out[key] = deep_merge(out[key], value)
        else:
            out[key] = copy.deepcopy(value)
    return out


def read_yaml(path: Path) -> dict[str, Any]:
    """A YAML mapping from ``path``, or a one-line ConfigError naming the file and the line."""
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise ConfigError(f"config file {path} does not exist; check the path") from None
    except OSError as exc:
        raise ConfigError(f"cannot read config file {path}: {exc.strerror}") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(exc, "problem", None) or "invalid YAML"
        raise ConfigError(f"malformed YAML in {path}{where}: {problem}; fix the syntax there") from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ConfigError(f"{path} must hold a mapping of sections, not a {type(data).__name__}")
    return data


def parse_override(text: str) -> tuple[list[str], Any]:
    """``"agent.learning_rate=1e-4"`` -> (["agent", "learning_rate"], 1e-4); values are YAML scalars."""
    key, sep, raw = text.partition("=")
    if not sep or not key.strip():
        raise ConfigError(f"--set {text!r} is not of the form section.key=value, e.g. agent.gamma=0.95")
    path = key.strip().split(".")
    if path[0] not in SECTIONS or len(path) < 2:
        raise ConfigError(
            f"--set {key!r}: keys start with one of {', '.join(SECTIONS)} and name a field, "
            "e.g. agent.learning_rate=1e-4"
        )
    try:
        value = yaml.safe_load(raw) if raw.strip() else ""
    except yaml.YAMLError:
        value = raw
    if isinstance(value, str):
        value = _number_or_str(value)
    return path, value


def _number_or_str(value: str) -> Any:
    """YAML 1.1 reads ``1e-4`` as a string; accept it as the float a user means."""
    try:
        return float(value) if any(c in value.lower() for c in ".e") else int(value)
    except ValueError:
        return value


def apply_overrides(data: Mapping[str, Any], overrides: Iterable[str]) -> dict[str, Any]:
    out = copy.deepcopy(dict(data))
    for text in overrides:
        path, value = parse_override(text)
        node = out
        for part in path[:-1]:
            node = node.setdefault(part, {})
            if not isinstance(node, dict):
                raise ConfigError(f"--set {text!r}: {part} is a value, not a section")
        node[path[-1]] = value
    return out


def format_validation_error(section: str, error: ValidationError) -> str:
    """``agent.learning_rate: Input should be greater than 0`` (first error, plus a count)."""
    errors = error.errors()
    first = errors[0]
    loc = ".".join(str(p) for p in (section, *first["loc"]))
    msg = first["msg"]
    if first["type"] == "extra_forbidden":
        msg = "unknown key; see `metazoo config show` for the valid keys"
    more = f" (and {len(errors) - 1} more)" if len(errors) > 1 else ""
    return f"{loc}: {msg}{more}"


def validate_section(section: str, model: type[BaseModel], data: Any) -> BaseModel:
    if data is None:
        data = {}
    if not isinstance(data, Mapping):
        raise ConfigError(f"{section}: must be a mapping of keys to values, not {type(data).__name__}")
    try:
        return model.model_validate(dict(data))
    except ValidationError as exc:
        raise ConfigError(format_validation_error(section, exc)) from None


def check_sections(data: Mapping[str, Any], source: str) -> None:
    unknown = sorted(set(data) - set(SECTIONS) - {"presets", "agents"})
    if unknown:
        raise ConfigError(
            f"{source}: unknown section {unknown[0]!r}; an experiment has {', '.join(SECTIONS)}"
        )


def layer_of(data: Mapping[str, Any], *, agent: str, preset: str, source: str) -> dict[str, Any]:
    """The sections one defaults file contributes for ``agent`` and ``preset``."""
    check_sections(data, source)
    base = {k: v for k, v in data.items() if k in SECTIONS}
    agents = data.get("agents") or {}
    if agent in agents:
        base = deep_merge(base, {"agent": agents[agent]})
    presets = data.get("presets") or {}
    if preset in presets:
        preset_data = presets[preset] or {}
        check_sections(preset_data, f"{source} preset {preset!r}")
        base = deep_merge(base, layer_of(preset_data, agent=agent, preset="", source=source))
    return base


def to_yaml(data: Mapping[str, Any]) -> str:
    return yaml.safe_dump(dict(data), sort_keys=False, default_flow_style=False)
