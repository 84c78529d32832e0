"""Every code example of docs/writing-plugins.md and docs/hooks.md runs, so the docs cannot drift from the code.

Each page is one session, like a notebook: its ``python`` blocks run in order in one namespace, then
the ``@hookimpl`` functions they defined are registered as a plugin and the command line is run on
it, and every ``test_*`` function they defined is called with real fixtures. ``yaml`` blocks are
read as config layers and validated by the config models; ``toml`` blocks are parsed; every
``metazoo ...`` line of a ``bash`` block is parsed by the real command line.
"""

from __future__ import annotations

import re
import shlex
import sys
from pathlib import Path

import pytest
import yaml

from metazoo import plugins
from metazoo.cli import build_parser
from metazoo.config import ExperimentSettings, layer_of, validate_section

REPO = Path(__file__).resolve().parents[1]
EXAMPLE_SRC = REPO / "examples" / "metazoo-example-plugin" / "src"
PAGES = ("writing-plugins.md", "hooks.md")
FENCE = re.compile(r"^```(\w*)\n(.*?)^```", re.M | re.S)


def blocks(page: str, language: str) -> list[str]:
    text = (REPO / "docs" / page).read_text()
    return [body for lang, body in FENCE.findall(text) if lang == language]


@pytest.fixture()
def example_on_path(monkeypatch):
    monkeypatch.syspath_prepend(str(EXAMPLE_SRC))
    yield
    for name in [m for m in sys.modules if m.startswith("metazoo_example")]:
        del sys.modules[name]
    plugins.reset()


def run_page(page: str) -> dict:
    # The page's plugin.py block is the example package's module: it finds its configs from its own file.
    namespace: dict = {"__name__": f"docs_{page.replace('-', '_').removesuffix('.md')}",
                       "__file__": str(EXAMPLE_SRC / "metazoo_example" / "plugin.py")}
    for i, code in enumerate(blocks(page, "python")):
        exec(compile(code, f"docs/{page} (python block {i + 1})", "exec"), namespace)  # noqa: S102
    return namespace


def as_plugin(namespace: dict) -> type:
    """The ``@hookimpl`` functions of ``namespace``, as one plugin object."""
    hooks = {k: v for k, v in namespace.items() if callable(v) and hasattr(v, "metazoo_impl")}
    assert hooks, "the page defines no hook implementation"
    return type("DocsPlugin", (), {k: staticmethod(v) for k, v in hooks.items()})


def call_tests(namespace: dict, fixtures: dict) -> list[str]:
    called = []
    for name, fn in namespace.items():
        if name.startswith("test_") and callable(fn):
            fn(**{arg: fixtures[arg] for arg in fn.__code__.co_varnames[: fn.__code__.co_argcount]})
            called.append(name)
    return called


@pytest.mark.parametrize("page", PAGES)
def test_every_page_has_python_examples(page):
    assert len(blocks(page, "python")) >= 3


def test_writing_plugins_examples_run(example_on_path, metazoo_plugin, metazoo_cli, tmp_path):
    namespace = run_page("writing-plugins.md")
    assert namespace["agent"].num_timesteps >= 64  # the sketch of a run trained its agent
    registry = metazoo_plugin(as_plugin(namespace), name="docs-example")
    assert registry.entry("method", "context-mean").obj is namespace["ContextMean"]
    assert registry.entry("task_sampler", "goal-1d").obj is namespace["GoalOneD"]
    code, out, err = metazoo_cli("plugins")
    assert code == 0 and "docs-example" in out and "docs-example" not in err
    plugins.unregister_plugin("docs-example")
    called = call_tests(namespace, {"metazoo_plugin": metazoo_plugin, "metazoo_cli": metazoo_cli,
                                    "tmp_path": tmp_path})
    assert called == ["test_contracts", "test_trains"]


def test_hooks_examples_run(example_on_path, metazoo_plugin, metazoo_cli):
    namespace = run_page("hooks.md")
    metazoo_plugin(as_plugin(namespace), name="docs-hooks")
    code, out, err = metazoo_cli("hello")
    assert (code, out) == (0, "hello\n"), err
    assert plugins.registry().entry("task_sampler", "goal-1d").plugin == "docs-hooks"
    axes = dict(plugins.tune_search_space("context-mean", "ppo", "goal-1d", {"agent.gamma": [0.9]}))
    assert axes["docs-hooks"] == {"method.history_length": [8, 32]}
    assert dict(plugins.tune_search_space("emerald", "ppo", "goal-1d", {})).get("docs-hooks") is None


@pytest.mark.parametrize("page", PAGES)
def test_yaml_examples_are_valid_config_layers(page):
    from metazoo.plugins import registry

    found = blocks(page, "yaml")
    for text in found:
        data = yaml.safe_load(text)
        presets = [None, *(data.get("presets") or {})]
        for agent in registry().names("agent"):
            for preset in presets:
                layer = layer_of(data, agent=agent, preset=preset or "", source=page)
                validate_section("experiment", ExperimentSettings, layer.get("experiment"))
                validate_section("agent", registry().get("agent", agent).config_model, layer.get("agent"))
    assert found or page == "hooks.md"


def test_toml_and_shell_examples():
    tomllib = pytest.importorskip("tomllib")
    for text in blocks("writing-plugins.md", "toml"):
        assert "metazoo" in tomllib.loads(text)["project"]["entry-points"]
    commands = [line for text in blocks("writing-plugins.md", "bash") for line in text.splitlines()
                if line.startswith("metazoo ")]
    assert commands
    parser = build_parser()
    for line in commands:
        args = parser.parse_args(shlex.split(line, comments=True)[1:])
        assert callable(args.func), line
