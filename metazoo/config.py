"""Configuration: pydantic models, YAML layers and ``--set`` overrides, validated in one pass.

An experiment is four sections, each validated by the model of the component it configures::

    experiment: {method: emerald, agent: sac, family: pendulum, preset: cpu, seed: 0, ...}
    method:     {...}   # the method's config_model
    agent:      {...}   # the agent's config_model
    family:     {...}   # the task sampler's config_model

Layers, lowest first: the models' defaults; ``families/<family>.yaml``; ``<method>/<family>.yaml``
(its ``agents.<agent>`` part too: agent keys, and ``experiment`` and ``method`` mappings that apply with that
agent only, e.g. its budget), each
file's ``presets.<preset>`` part right after it; the user's
``--config`` file; ``--set key=value`` overrides.
"""

from __future__ import annotations

import copy
import difflib
import re
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Annotated, Any

import yaml
from pydantic import AfterValidator, BaseModel, ConfigDict, Field, PositiveInt, ValidationError

from metazoo.errors import ConfigError

#: The largest seed numpy and SB3 accept (``np.random.seed`` takes 32-bit unsigned integers).
MAX_SEED = 2**32 - 1

#: Hidden layer sizes of a network: at least one layer, each a positive number of units.
LayerSizes = Annotated[list[PositiveInt], Field(min_length=1)]


def _entropy_coefficient(value: float | str) -> float | str:
    """SB3's ``ent_coef``: a non-negative float, ``"auto"``, or ``"auto_<initial value>"``."""
    if isinstance(value, str):
        if not re.fullmatch(r"auto(_\d+(\.\d*)?([eE][-+]?\d+)?)?", value):
            raise ValueError(f"{value!r} is neither a number nor 'auto' / 'auto_<initial value>' (e.g. auto_0.1)")
        if value.startswith("auto_") and float(value[5:]) <= 0:
            raise ValueError(f"{value!r}: the initial value after 'auto_' must be positive")
    elif value < 0:
        raise ValueError("must be a non-negative number, 'auto' or 'auto_<initial value>'")
    return value


#: An entropy coefficient as SB3 understands it; validated here, so that SB3 never sees a bad one.
EntropyCoefficient = Annotated[float | str, AfterValidator(_entropy_coefficient)]


class ComponentConfig(BaseModel):
    """Base of every component's config: unknown keys are errors, every field is described."""

    model_config = ConfigDict(extra="forbid", validate_assignment=True)


class ExperimentSettings(ComponentConfig):
    """What the run is: which components, which budget, how it is evaluated and saved."""

    method: str = Field("emerald", description="Method plugin name (see `metazoo list`).")
    agent: str = Field("sac", description="Agent plugin name: ppo or sac.")
    family: str = Field("pendulum", description="Task family name (see `metazoo list`).")
    preset: str = Field("cpu", description="Named budget preset: 'paper' or 'cpu'.")
    seed: int = Field(0, ge=0, le=MAX_SEED, description="Seed of every random number generator in the run "
                      "(0 to 2**32-1).")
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
    except UnicodeDecodeError as exc:
        raise ConfigError(f"config file {path} is not UTF-8 text (byte {exc.start}); save it as UTF-8") from None
    except OSError as exc:
        raise ConfigError(f"cannot read config file {path}: {exc.strerror}; check the path") from None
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


def format_validation_error(section: str, error: ValidationError, model: type[BaseModel] | None = None,
                            sources: Sequence[str | Path] = ()) -> str:
    """``agent.learning_rate: Input should be greater than 0`` (first error, plus a count).

    An unknown key is located in the YAML ``sources`` it came from (file and line) and, given the
    ``model``, answered with the closest valid key.
    """
    errors = error.errors()
    first = errors[0]
    loc = ".".join(str(p) for p in (section, *first["loc"]))
    msg = first["msg"].removeprefix("Value error, ")
    if first["type"] == "extra_forbidden":
        key = str(first["loc"][-1])
        where = locate_key(section, key, sources)
        close = difflib.get_close_matches(key, list(model.model_fields), n=1, cutoff=0.6) if model else []
        msg = "unknown key" + (f" in {where}" if where else "") + (
            f"; did you mean {close[0]!r}?" if close else "; see `metazoo config show --fields` for the valid keys")
    more = f" (and {len(errors) - 1} more)" if len(errors) > 1 else ""
    return f"{loc}: {msg}{more}"


def locate_key(section: str, key: str, sources: Sequence[str | Path]) -> str | None:
    """``"FILE line N"`` of the last YAML file among ``sources`` that sets ``key`` in ``section``.

    The last one wins because later files override earlier ones. A key counts wherever the layering
    reads it: ``section.key``, ``presets.<p>.section.key``, for the agent section ``agents.<a>.key`` and for
    the experiment and method sections ``agents.<a>.<section>.key`` too.
    """
    found = None
    for source in sources:
        try:
            root = yaml.compose(Path(source).read_text())
        except (OSError, UnicodeDecodeError, yaml.YAMLError):
            continue
        line = _key_line(root, key, section, ())
        if line is not None:
            found = f"{source} line {line}"
    return found


def _key_line(node: Any, key: str, section: str, path: tuple[str, ...]) -> int | None:
    if not isinstance(node, yaml.MappingNode):
        return None
    for key_node, value in node.value:
        name = str(key_node.value)
        if name == key and (section in path or (section == "agent" and "agents" in path)):
            return key_node.start_mark.line + 1
        line = _key_line(value, key, section, (*path, name))
        if line is not None:
            return line
    return None


def validate_section(section: str, model: type[BaseModel], data: Any,
                     sources: Sequence[str | Path] = ()) -> BaseModel:
    """``data`` validated by ``model``, or a one-line ConfigError locating the first problem."""
    if data is None:
        data = {}
    if not isinstance(data, Mapping):
        raise ConfigError(f"{section}: must be a mapping of keys to values, not {type(data).__name__}")
    try:
        return model.model_validate(dict(data))
    except ValidationError as exc:
        raise ConfigError(format_validation_error(section, exc, model, sources)) from None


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
        base = deep_merge(base, agent_layer(agents[agent], f"{source} agents.{agent}"))
    presets = data.get("presets") or {}
    if preset in presets:
        preset_data = presets[preset] or {}
        check_sections(preset_data, f"{source} preset {preset!r}")
        base = deep_merge(base, layer_of(preset_data, agent=agent, preset="", source=source))
    return base


#: Sections an ``agents.<agent>`` part may hold beside the agent's own keys.
AGENT_SCOPED_SECTIONS = ("experiment", "method")


def agent_layer(data: Any, source: str) -> dict[str, Any]:
    """What ``agents.<agent>`` contributes: its keys to the agent section, its ``experiment`` and ``method``
    mappings (if any) to those sections, so that one agent can have its own budget (PPO needs more
    transitions than SAC on Pendulum) and a method the schedule that goes with it."""
    if data is None:
        return {}
    if not isinstance(data, Mapping):
        raise ConfigError(f"{source}: must be a mapping of agent keys to values, not {type(data).__name__}")
    keys = dict(data)
    layer: dict[str, Any] = {"agent": keys}
    for section in AGENT_SCOPED_SECTIONS:
        value = keys.pop(section, None)
        if value is None:
            continue
        if not isinstance(value, Mapping):
            raise ConfigError(f"{source}.{section}: must be a mapping of {section} keys to values, "
                              f"not {type(value).__name__}")
        layer[section] = value
    return layer


def to_yaml(data: Mapping[str, Any]) -> str:
    return yaml.safe_dump(dict(data), sort_keys=False, default_flow_style=False)
