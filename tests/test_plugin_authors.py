"""A plugin author's mistakes, through the command line: each is one clear line, and metazoo keeps working."""

from __future__ import annotations

import importlib
import os
import subprocess
import sys
import types
import warnings
from pathlib import Path

import pytest

from metazoo import hookimpl, plugins
from metazoo.apps.testing import FakeTaskSampler, make_plugin
from metazoo.plugins import PluginHookWarning, PluginRegistrationWarning

PLUGIN_SOURCE = '''
from metazoo import Method, hookimpl


class Authored(Method):
    """A method an author is writing."""

    name = "authored"

    def wrap_env(self, venv, *, training):
        return venv


@hookimpl
def register_method(register):  # misspelled: the hook is register_methods
    register(Authored)


@hookimpl
def register_methods(register):
    register(Authored)
'''


def _installed(root: Path, module: str, source: str, entry: str) -> Path:
    """A distribution on ``root`` whose ``metazoo`` entry point ``entry`` is ``module``, as pip would leave it."""
    (root / f"{module}.py").write_text(source)
    info = root / f"{module}-1.0.dist-info"
    info.mkdir()
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {module}\nVersion: 1.0\n")
    (info / "entry_points.txt").write_text(f"[metazoo]\n{entry} = {module}\n")
    return root


@pytest.fixture()
def installed_plugin(tmp_path, monkeypatch):
    """The ``authored_mz`` plugin, pip-installed (on sys.path with its entry point)."""
    monkeypatch.syspath_prepend(str(_installed(tmp_path, "authored_mz", PLUGIN_SOURCE, "authored")))
    importlib.invalidate_caches()
    monkeypatch.delenv("METAZOO_DISABLE_PLUGINS", raising=False)
    plugins.reset()
    yield importlib.import_module("authored_mz")
    sys.modules.pop("authored_mz", None)
    plugins.reset()


def test_a_misspelled_hook_is_a_warning_naming_plugin_hook_and_the_closest_hook(installed_plugin, metazoo_cli):
    with pytest.warns(PluginHookWarning) as caught:
        code, out, _ = metazoo_cli("list")
    assert code == 0 and "authored" in out and "emerald" in out
    assert [str(w.message) for w in caught] == [
        "metazoo plugin 'authored': implements 'register_method', which is not a metazoo hook; did you mean "
        "'register_methods'? it is ignored (the hooks are listed in docs/hooks.md)"]
    code, out, _ = metazoo_cli("plugins")
    assert code == 0 and "implements 'register_method'" in out and "classic" in out


def test_a_name_registered_twice_keeps_the_first_and_the_cli_works(metazoo_plugin, metazoo_cli):
    from metazoo_plain.method import Plain

    class Impostor(Plain):
        """Not the plain method."""

        name = "none"

    first = types.SimpleNamespace(register_methods=hookimpl(lambda register: register(Impostor)))
    metazoo_plugin(first, name="impostor")
    metazoo_plugin(make_plugin(methods=[Impostor]), name="second-impostor")
    plugins.reset()  # the registry is built again inside the command, which warns
    with pytest.warns(PluginRegistrationWarning) as caught:
        code, out, _ = metazoo_cli("plugins")
    assert code == 0 and "classic" in out
    assert [str(w.message) for w in caught] == [
        "metazoo plugin 'second-impostor': registers method 'none', which plugin 'impostor' registered first; "
        "the first is kept (disable one with METAZOO_DISABLE_PLUGINS)"]
    assert "registers method 'none', which plugin 'impostor' registered first" in out
    assert plugins.registry().entry("method", "none").plugin == "impostor"


def test_an_installed_plugin_registering_a_taken_name_warns_in_one_line_in_the_real_command(tmp_path):
    source = PLUGIN_SOURCE.replace('name = "authored"', 'name = "emerald"')
    path = os.pathsep.join([str(_installed(tmp_path, "taken_mz", source, "taken")), os.environ.get("PYTHONPATH", "")])
    env = {**os.environ, "PYTHONPATH": path}
    env.pop("METAZOO_DISABLE_PLUGINS", None)
    out = subprocess.run([sys.executable, "-m", "metazoo.cli", "plugins"], env=env, capture_output=True, text=True,
                         timeout=300)
    assert out.returncode == 0, out.stderr
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 2 and "Traceback" not in out.stderr, out.stderr
    assert "did you mean 'register_methods'?" in lines[0]
    assert "registers method 'emerald', which plugin 'emerald' registered first; the first is kept" in lines[1]
    assert "taken" in out.stdout and "emerald" in out.stdout


def test_a_typo_in_a_plugin_yaml_names_the_file_the_line_and_the_closest_key(tmp_path, metazoo_plugin, metazoo_cli):
    from metazoo_emerald.method import Emerald

    class Mine(Emerald):
        name = "mine"

    root = tmp_path / "configs"
    (root / "mine").mkdir(parents=True)
    yaml_file = root / "mine" / "fake.yaml"
    yaml_file.write_text("method:\n  latent_dim: 4\npresets:\n  cpu:\n    method: {histroy_length: 5}\n")
    obj = make_plugin(methods=[Mine], task_samplers=[FakeTaskSampler])
    obj.register_config_roots = hookimpl(lambda register: register(root))
    metazoo_plugin(obj, name="mine")
    code, _, err = metazoo_cli("config", "show", "--method", "mine", "--agent", "ppo", "--family", "fake")
    assert code != 0
    assert err.strip() == (f"metazoo: error: method.histroy_length: unknown key in {yaml_file} line 5; "
                           "did you mean 'history_length'?")


def test_the_fixture_takes_the_module_of_a_plugin_that_is_also_pip_installed(installed_plugin, metazoo_plugin):
    registry = metazoo_plugin(installed_plugin, name="under-test")
    assert registry.entry("method", "authored").plugin == "under-test"
    assert "authored" not in plugins.plugin_infos()  # the installed copy of the same module is skipped


def test_the_fixture_takes_components_of_a_plugin_that_is_also_pip_installed(installed_plugin, metazoo_plugin,
                                                                             metazoo_cli):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        registry = metazoo_plugin(methods=[installed_plugin.Authored], name="components-under-test")
    assert registry.entry("method", "authored").plugin == "components-under-test"
    # a plugin registered in code shadows the installed one quietly
    assert not [w for w in caught if issubclass(w.category, PluginRegistrationWarning)]
    code, out, _ = metazoo_cli("list")
    assert code == 0 and "authored" in out


def test_a_builtin_method_on_a_new_family_gets_the_presets_budget(tmp_path, metazoo_plugin, metazoo_cli):
    import yaml

    metazoo_plugin(task_samplers=[FakeTaskSampler])
    shown = {}
    for preset in ("cpu", "paper"):
        code, out, err = metazoo_cli("config", "show", "--method", "emerald", "--agent", "ppo", "--family", "fake",
                                     "--preset", preset)
        assert code == 0, err
        shown[preset] = yaml.safe_load(out)["method"]
    assert (shown["cpu"]["offline_steps"], shown["cpu"]["epochs"]) == (5000, 30)
    assert (shown["paper"]["offline_steps"], shown["paper"]["epochs"]) == (50000, 3000)
    code, _, err = metazoo_cli("train", "--method", "emerald", "--agent", "ppo", "--family", "fake", "--preset",
                               "paper", "--run-dir", str(tmp_path / "run"))
    assert code != 0 and "leaves no policy steps after method.offline_steps=50000" in err
    assert list(tmp_path.iterdir()) == []
