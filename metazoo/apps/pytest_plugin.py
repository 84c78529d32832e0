"""pytest fixtures for metazoo plugin authors (loaded automatically once metazoo is installed).

    def test_my_method_trains(metazoo_plugin, metazoo_cli, tmp_path):
        metazoo_plugin(methods=[MyMethod], task_samplers=[FakeTaskSampler])   # for this test only
        code, out, err = metazoo_cli("train", "--method", "mine", "--agent", "ppo", "--family", "fake",
                                     "--set", "experiment.total_steps=64", "--run-dir", str(tmp_path / "run"))
        assert code == 0

Fixtures: ``metazoo_plugin`` (register components or a plugin object for one test),
``metazoo_cli`` (run the command line in-process, returning exit code, stdout and stderr),
``fake_sampler`` (the ``fake`` task family of ``metazoo.apps.testing``).

pytest loads this module (through the ``pytest11`` entry point) in every session of an environment
where metazoo is installed with pytest, which its ``test`` extra brings (``pip install "metazoo[test]"``);
the testing kit itself is imported when a test asks for a fixture.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Iterator
from typing import TYPE_CHECKING, Any

import pytest

if TYPE_CHECKING:
    from metazoo.apps.testing import FakeTaskSampler
    from metazoo.registry import Registry

_names = itertools.count()


@pytest.fixture
def metazoo_plugin() -> Iterator[Callable[..., Registry]]:
    """Register a plugin for the current test; it is removed afterwards.

    ``metazoo_plugin(obj, name=None, version="0")`` registers a plugin object (a module, or anything
    with ``@hookimpl`` functions); ``metazoo_plugin(methods=[A], task_samplers=[B], ...)`` builds one
    with ``metazoo.apps.testing.make_plugin``. Returns the registry with the plugin loaded.

    The plugin may also be pip-installed (the usual state of its author's environment): plugins
    registered here load before the installed ones, an installed entry point that is the same module
    is skipped, and the names registered here win over the installed ones without a warning.
    """
    from metazoo import plugins
    from metazoo.apps.testing import make_plugin

    registered: list[str] = []

    def register(obj: Any = None, name: str | None = None, version: str = "0", **components: Any) -> Registry:
        if obj is None:
            obj = make_plugin(**components)
        name = name or f"test-plugin-{next(_names)}"
        plugins.register_plugin(obj, name, version)
        registered.append(name)
        return plugins.registry()

    yield register
    for name in registered:
        plugins.unregister_plugin(name)
    plugins.reset()


@pytest.fixture
def metazoo_cli(capsys: pytest.CaptureFixture[str]) -> Callable[..., tuple[int, str, str]]:
    """Run ``metazoo ARGS...`` in this process: returns (exit code, stdout, stderr)."""
    from metazoo.cli import main

    def run(*args: str) -> tuple[int, str, str]:
        capsys.readouterr()
        code = main(list(args))
        out, err = capsys.readouterr()
        return code, out, err

    return run


@pytest.fixture
def fake_sampler() -> FakeTaskSampler:
    """The fake task family (a repeated bandit, 8 steps, discrete or continuous actions)."""
    from metazoo.apps.testing import FakeTaskSampler

    return FakeTaskSampler()
