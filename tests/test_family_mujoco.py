"""HalfCheetah (volume) and HalfCheetah (direction): task sets, in-place scaling, rewards, smoke runs."""

from __future__ import annotations

import json
import sys

import numpy as np
import pytest

pytest.importorskip("mujoco")

from gymnasium.envs.mujoco.half_cheetah_v5 import HalfCheetahEnv  # noqa: E402

from metazoo import cli, plugins  # noqa: E402
from metazoo.envs import make_vec_env  # noqa: E402
from metazoo.interfaces import Task  # noqa: E402

TRAIN = {0.75, 0.85, 1.00, 1.15, 1.25}


def sampler(family: str, **config):
    cls = plugins.registry().get("task_sampler", family)
    return cls(cls.config_model(**config), seed=0)


def values_of(dist) -> set[tuple[float, float]]:
    return {(t.values["mass"], t.values["damping"]) for t in dist.tasks}


def test_volume_task_sets_are_design_14_with_cadm_pairing():
    sets = sampler("halfcheetah-volume").task_sets()
    assert list(sets) == ["train", "moderate", "extreme"]
    (train,) = sets["train"]
    assert values_of(train) == {(m, d) for m in TRAIN for d in TRAIN} and len(train) == 25
    # Each test environment draws mass and damping from the same two-value set.
    pairs = {regime: [values_of(d) for d in sets[regime]] for regime in ("moderate", "extreme")}
    square = lambda a, b: {(m, d) for m in (a, b) for d in (a, b)}  # noqa: E731
    assert pairs["moderate"] == [square(0.4, 0.5), square(1.5, 1.6)]
    assert pairs["extreme"] == [square(0.2, 0.3), square(1.7, 1.8)]
    assert sampler("halfcheetah-volume").horizon == 1000


def test_direction_task_sets_are_plus_minus_one_in_train_and_test():
    s = sampler("halfcheetah-direction")
    sets = s.task_sets()
    assert list(sets) == ["train", "test"]
    for regime in sets.values():
        assert [sorted(t.values["direction"] for t in d.tasks) for d in regime] == [[-1.0, 1.0]]
    assert s.horizon == 1000


def test_masses_and_dampings_scale_from_originals_without_drift():
    s = sampler("halfcheetah-volume")
    env = s.make_env("continuous")
    fresh = HalfCheetahEnv()  # the model as gymnasium loads it
    mass0, damping0 = fresh.model.body_mass.copy(), fresh.model.dof_damping.copy()
    assert np.array_equal(env.original_mass, mass0) and np.array_equal(env.original_damping, damping0)
    assert (damping0 > 0).sum() == 6 and (mass0 > 0).sum() == 7  # six joints, seven links
    tasks = [t for dists in s.task_sets().values() for d in dists for t in d.tasks]
    rng = np.random.default_rng(0)
    for i in rng.integers(len(tasks), size=500):
        task = tasks[i]
        env.set_task(task)
        np.testing.assert_array_equal(env.model.body_mass, mass0 * task.values["mass"])
        np.testing.assert_array_equal(env.model.dof_damping, damping0 * task.values["damping"])
    env.set_task(Task.of("halfcheetah-volume", mass=1.0, damping=1.0))
    assert np.array_equal(env.model.body_mass, mass0) and np.array_equal(env.model.dof_damping, damping0)


def rollout(env, task: Task, steps: int = 40, seed: int = 3):
    """Rewards, x-velocities, observations and actions of a fixed random action sequence."""
    env.set_task(task)
    env.reset(seed=seed)
    actions = np.random.default_rng(seed).uniform(-1, 1, size=(steps, 6)).astype(np.float32)
    out = [env.step(a) for a in actions]
    rewards = np.array([o[1] for o in out])
    velocity = np.array([o[4]["x_velocity"] for o in out])
    return rewards, velocity, np.array([o[0] for o in out]), actions


def test_scaled_dynamics_differ_and_the_original_task_reproduces_gymnasium():
    env = sampler("halfcheetah-volume", ctrl_cost=0.1).make_env("continuous")
    heavy = rollout(env, Task.of("halfcheetah-volume", mass=1.8, damping=1.8))[2]
    light = rollout(env, Task.of("halfcheetah-volume", mass=0.2, damping=0.2))[2]
    assert np.abs(heavy - light).max() > 0.5
    # Scale 1 with gymnasium's control cost is gymnasium's HalfCheetah-v5, step for step.
    rewards, _, obs, actions = rollout(env, Task.of("halfcheetah-volume", mass=1.0, damping=1.0))
    ref = HalfCheetahEnv()
    ref.reset(seed=3)
    ref_out = [ref.step(a) for a in actions]
    np.testing.assert_allclose(obs, np.array([o[0] for o in ref_out]))
    np.testing.assert_allclose(rewards, [o[1] for o in ref_out])


@pytest.mark.parametrize("ctrl_cost", [0.05, 0.1])
def test_direction_reward_is_d_times_forward_velocity_minus_control_cost(ctrl_cost):
    env = sampler("halfcheetah-direction", ctrl_cost=ctrl_cost).make_env("continuous")
    fwd, v_fwd, obs_fwd, actions = rollout(env, Task.of("halfcheetah-direction", direction=1.0))
    bwd, v_bwd, obs_bwd, _ = rollout(env, Task.of("halfcheetah-direction", direction=-1.0))
    ctrl = ctrl_cost * np.square(actions).sum(axis=1)
    np.testing.assert_array_equal(obs_fwd, obs_bwd)  # the direction changes the reward only
    np.testing.assert_allclose(fwd, v_fwd - ctrl)
    np.testing.assert_allclose(bwd, -v_bwd - ctrl)
    assert np.abs(v_fwd).max() > 0.1  # the check above is not vacuous


def test_multitask_env_switches_scales_per_episode():
    s = sampler("halfcheetah-volume", horizon=5)
    venv = make_vec_env(s, s.task_sets()["extreme"], n_envs=1, action_kind="continuous", seed=0)
    venv.reset()
    seen = set()
    for _ in range(40):
        _, _, dones, infos = venv.step(np.zeros((1, 6), dtype=np.float32))
        if dones[0]:
            seen.add(infos[0]["task"])
        env = venv.envs[0].unwrapped
        ratio = env.model.body_mass[1] / env.original_mass[1]
        assert round(ratio, 6) in {0.2, 0.3, 1.7, 1.8}
    assert len(seen) >= 3


def smoke(tmp_path, method: str, agent: str, family: str, *extra: str) -> dict:
    """A tiny `metazoo train` through the CLI; returns results.json."""
    args = ["train", "--method", method, "--agent", agent, "--family", family, "--run-dir", str(tmp_path / "run"),
            "--quiet", "--set", "experiment.total_steps=600", "--set", "experiment.eval_every=100000",
            "--set", "experiment.eval_episodes=1", "--set", "family.horizon=50"]
    fields = plugins.registry().get("method", method).config_model.model_fields
    # Shrink a method's offline phase, if it has one (the zoo's names for its budget knobs).
    for key, value in (("offline_steps", 200), ("epochs", 1), ("probe_iterations", 2)):
        if key in fields:
            args += ["--set", f"method.{key}={value}"]
    args += (["--set", "agent.learning_starts=100", "--set", "agent.buffer_size=2000"] if agent == "sac" else
             ["--set", "agent.n_envs=2", "--set", "agent.n_steps=64", "--set", "agent.batch_size=32"])
    for e in extra:
        args += ["--set", e]
    assert cli.main(args) == 0
    return json.loads((tmp_path / "run" / "results.json").read_text())


def check_results(results: dict, regimes: list[str]) -> None:
    assert results["metric"] == "return" and list(results["regimes"]) == regimes
    assert results["env_steps"]["total"] >= 600
    for r in results["regimes"].values():
        assert np.isfinite(r["mean"]) and all(np.isfinite(e["mean"]) for e in r["envs"].values())


@pytest.mark.parametrize(("method", "agent"), [("emerald", "sac"), ("none", "ppo")])
def test_smoke_halfcheetah_volume(tmp_path, method, agent):
    check_results(smoke(tmp_path, method, agent, "halfcheetah-volume"), ["train", "moderate", "extreme"])


def method_agent_pairs() -> list[tuple[str, str]]:
    reg = plugins.registry()
    return [(m, a) for m, cls in sorted(reg.entries["method"].items()) for a in ("ppo", "sac")
            if cls.obj.agents is None or a in cls.obj.agents]


@pytest.mark.slow
@pytest.mark.parametrize("family", ["halfcheetah-volume", "halfcheetah-direction"])
@pytest.mark.parametrize(("method", "agent"), method_agent_pairs())
def test_smoke_every_method_and_agent(tmp_path, family, method, agent):
    regimes = ["train", "moderate", "extreme"] if family == "halfcheetah-volume" else ["train", "test"]
    check_results(smoke(tmp_path, method, agent, family), regimes)


def test_missing_mujoco_gives_a_one_line_install_hint(monkeypatch):
    from metazoo.errors import ConfigError

    monkeypatch.setitem(sys.modules, "metazoo_mujoco.envs", None)  # as if gymnasium's MuJoCo envs failed to import
    with pytest.raises(ConfigError, match=r"pip install 'mujoco==3\.3\.0'"):
        sampler("halfcheetah-direction").make_env("continuous")
