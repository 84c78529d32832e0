"""The core: no plugin imported with it, registry rules, config validation."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from metazoo import Method, plugins
from metazoo.config import parse_override
from metazoo.errors import ConfigError, IncompatibleError, RegistryError
from metazoo.experiment import resolve
from metazoo.registry import Registry


def test_importing_the_core_imports_no_plugin():
    code = ("import sys, metazoo, metazoo.cli, metazoo.train, metazoo.evaluate, metazoo.sequences; "
            "print([m for m in sys.modules if m.startswith('metazoo_')])")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_the_kernel_never_imports_the_applications():
    """``metazoo/*.py`` is the kernel and ``metazoo.apps`` is built on it, never the other way round. The one
    exception is the command line, ``metazoo/cli.py``, which puts the applications' subcommands beside the
    kernel's."""
    import ast

    import metazoo

    kernel = [p for p in Path(metazoo.__file__).parent.glob("*.py") if p.name != "cli.py"]
    offenders = []
    for path in kernel:
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                modules = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module:
                modules = [node.module] + [f"{node.module}.{alias.name}" for alias in node.names]
            else:
                continue
            if any(m == "metazoo.apps" or m.startswith("metazoo.apps.") for m in modules):
                offenders.append(f"{path.name}:{node.lineno}")
    assert len(kernel) > 10
    assert offenders == []


def test_the_core_never_branches_on_a_component_name():
    import pathlib

    import metazoo

    core = pathlib.Path(metazoo.__file__).parent
    for path in core.glob("*.py"):
        text = path.read_text()
        for name in ("'sac'", '"sac"', "'ppo'", '"ppo"', '"emerald"', "'emerald'"):
            assert f"== {name}" not in text, f"{path.name} compares against {name}"


def test_builtin_plugins_come_from_entry_points_with_versions():
    infos = plugins.plugin_infos()
    for name in ("agents", "classic", "emerald", "plain"):
        assert infos[name].error is None and infos[name].version
    prov = plugins.registry().provenance("method", "emerald")
    assert prov["plugin"] == "emerald" and prov["version"]


class _Fake(Method):
    name = "fake"

    def wrap_env(self, venv, *, training):
        return venv


def test_duplicate_registration_names_both_plugins():
    reg = Registry()
    reg.add("method", _Fake, plugin="first", version="1")
    with pytest.raises(RegistryError, match="registered twice: by plugin 'first' and by plugin 'second'"):
        reg.add("method", _Fake, plugin="second", version="1")


def test_wrong_type_says_what_to_inherit_from():
    reg = Registry()
    with pytest.raises(RegistryError, match="must be a class that inherits from metazoo.Method"):
        reg.add("method", object, "thing", plugin="p", version="1")


def test_unknown_name_lists_valid_ones_and_the_closest():
    with pytest.raises(RegistryError, match=r"unknown method 'emerlad'; did you mean 'emerald'\? valid methods:"):
        plugins.registry().get("method", "emerlad")
    with pytest.raises(RegistryError, match=r"unknown family 'pendulm'; did you mean 'pendulum'\? valid families:"):
        plugins.registry().get("task_sampler", "pendulm")


def test_config_errors_are_located():
    with pytest.raises(ConfigError, match=r"^agent.learning_rate: Input should be greater than 0"):
        resolve(method="none", agent="sac", overrides=["agent.learning_rate=-1"])
    with pytest.raises(ConfigError, match=r"^method.not_a_key: unknown key"):
        resolve(method="emerald", overrides=["method.not_a_key=3"])
    with pytest.raises(ConfigError, match="unknown preset 'fast'"):
        resolve(preset="fast")


def test_sac_on_discrete_only_family_is_incompatible():
    from metazoo.interfaces import TaskSampler

    class DiscreteOnly(TaskSampler):
        name = "discrete-only"
        action_kinds = ("discrete",)

    from metazoo.experiment import choose_action_kind

    with pytest.raises(IncompatibleError, match="agent 'sac' needs continuous actions"):
        choose_action_kind(DiscreteOnly, plugins.registry().get("agent", "sac"))
    assert choose_action_kind(plugins.registry().get("task_sampler", "cartpole"),
                              plugins.registry().get("agent", "ppo")) == "discrete"


def test_overrides_parse_yaml_scalars():
    assert parse_override("agent.learning_rate=1e-4") == (["agent", "learning_rate"], 1e-4)
    assert parse_override("agent.net_arch=[32, 32]") == (["agent", "net_arch"], [32, 32])
    with pytest.raises(ConfigError, match="keys start with one of"):
        parse_override("learning_rate=3")


def test_layers_apply_in_order():
    exp = resolve(method="emerald", agent="sac", family="pendulum", preset="paper")
    assert exp.settings.total_steps == 500_000 and exp.method.epochs == 3000 and exp.agent.learning_rate == 1e-4
    cpu = resolve(method="emerald", agent="sac", family="pendulum", preset="cpu",
                  overrides=["method.epochs=7"])
    assert cpu.method.epochs == 7 and cpu.method.latent_dim == 8 and cpu.method.learning_rate == 1e-3
    assert cpu.agent.buffer_size == 50_000


def test_an_agent_can_have_its_own_budget_in_a_defaults_file(monkeypatch, tmp_path):
    from metazoo import experiment
    from metazoo.config import locate_key

    family = tmp_path / "families" / "pendulum.yaml"
    family.parent.mkdir()
    family.write_text("presets:\n  cpu:\n    experiment: {total_steps: 30000, eval_every: 10000}\n"
                      "    agents:\n      ppo:\n        gamma: 0.9\n"
                      "        experiment: {total_steps: 200000}\n")
    monkeypatch.setattr(experiment, "config_roots", lambda: [tmp_path])
    ppo = resolve(method="none", agent="ppo", family="pendulum", preset="cpu")
    sac = resolve(method="none", agent="sac", family="pendulum", preset="cpu")
    assert (ppo.settings.total_steps, ppo.settings.eval_every, ppo.agent.gamma) == (200_000, 10_000, 0.9)
    assert (sac.settings.total_steps, sac.agent.gamma) == (30_000, 0.99)
    assert locate_key("experiment", "total_steps", [family]).startswith(f"{family} line ")
    assert resolve(method="none", agent="ppo", family="pendulum", preset="cpu",
                   overrides=["experiment.total_steps=5000"]).settings.total_steps == 5000


def test_an_agent_part_can_set_the_methods_keys_for_that_agent_alone(tmp_path):
    user = tmp_path / "mine.yaml"
    user.write_text("presets:\n  cpu:\n    agents:\n      ppo:\n        method: {latent_dim: 3}\n")
    ppo = resolve(method="emerald", agent="ppo", family="pendulum", preset="cpu", config_file=user)
    sac = resolve(method="emerald", agent="sac", family="pendulum", preset="cpu", config_file=user)
    assert (ppo.method.latent_dim, sac.method.latent_dim) == (3, 8)
    user.write_text("agents:\n  ppo:\n    method: 3\n")
    with pytest.raises(ConfigError, match=r"mine.yaml agents.ppo.method: must be a mapping of method keys"):
        resolve(method="emerald", agent="ppo", family="pendulum", config_file=user)


def test_a_users_config_file_nests_like_a_defaults_file(tmp_path):
    user = tmp_path / "mine.yaml"
    user.write_text("agents:\n  ppo:\n    gamma: 0.95\n    experiment: {total_steps: 1234}\n"
                    "presets:\n  cpu:\n    agent: {learning_rate: 0.0005}\n")
    ppo = resolve(method="none", agent="ppo", family="pendulum", config_file=user, overrides=["agent.gamma=0.8"])
    sac = resolve(method="none", agent="sac", family="pendulum", config_file=user)
    assert (ppo.settings.total_steps, ppo.agent.gamma, ppo.agent.learning_rate) == (1234, 0.8, 0.0005)
    assert (sac.settings.total_steps, sac.agent.gamma, sac.agent.learning_rate) == (30_000, 0.99, 0.0005)
    paper = resolve(method="none", agent="sac", family="pendulum", preset="paper", config_file=user)
    assert paper.agent.learning_rate == 0.0003
    user.write_text("agents: {ppo: 3}\n")
    with pytest.raises(ConfigError, match=r"mine.yaml agents.ppo: must be a mapping"):
        resolve(method="none", agent="ppo", family="pendulum", config_file=user)


def test_the_shipped_pendulum_preset_gives_ppo_the_budget_it_learns_in():
    ppo = resolve(method="none", agent="ppo", family="pendulum", preset="cpu")
    sac = resolve(method="none", agent="sac", family="pendulum", preset="cpu")
    assert ppo.settings.total_steps > sac.settings.total_steps == 30_000


def test_a_methods_defaults_file_applies_to_every_family_below_its_family_file(monkeypatch, tmp_path):
    from metazoo import experiment

    (tmp_path / "stacked").mkdir()
    (tmp_path / "stacked" / "defaults.yaml").write_text(
        "method: {history_length: 6}\npresets:\n  cpu:\n    method: {reset_on: trial}\n")
    (tmp_path / "stacked" / "pendulum.yaml").write_text("method: {history_length: 4}\n")
    monkeypatch.setattr(experiment, "config_roots", lambda: [tmp_path])
    on_pendulum = resolve(method="stacked", agent="sac", family="pendulum", preset="cpu")
    on_cartpole = resolve(method="stacked", agent="ppo", family="cartpole", preset="cpu")
    assert (on_pendulum.method.history_length, on_pendulum.method.reset_on) == (4, "trial")
    assert (on_cartpole.method.history_length, on_cartpole.method.reset_on) == (6, "trial")
    _, sources = experiment.defaults_layers("stacked", "sac", "pendulum", "cpu")
    assert [Path(s).name for s in sources] == ["defaults.yaml", "pendulum.yaml"]
