"""Meta-World ML1 / ML10: splits, goals, task switching, success counting, missing package, smoke runs."""

from __future__ import annotations

import pickle
import subprocess
import sys

import numpy as np
import pytest
from metazoo_metaworld.sampler import INSTALL_HINT, ML1_TASKS
from test_family_mujoco import method_agent_pairs, smoke

from metazoo import cli, plugins
from metazoo.envs import make_vec_env, spec_of
from metazoo.errors import ConfigError
from metazoo.evaluate import evaluate_distribution
from metazoo.interfaces import TaskSampler

ML10_TRAIN = {"reach-v3", "push-v3", "pick-place-v3", "door-open-v3", "drawer-close-v3", "button-press-topdown-v3",
              "peg-insert-side-v3", "window-open-v3", "sweep-v3", "basketball-v3"}
ML10_TEST = {"drawer-open-v3", "door-close-v3", "shelf-place-v3", "sweep-into-v3", "lever-pull-v3"}


@pytest.fixture
def metaworld():
    return pytest.importorskip("metaworld")


def sampler(family: str, seed: int = 0, **config) -> TaskSampler:
    cls = plugins.registry().get("task_sampler", family)
    return cls(cls.config_model(**config), seed=seed)


def rand_vecs(mw_tasks) -> np.ndarray:
    return np.array([pickle.loads(t.data)["rand_vec"] for t in mw_tasks])


def test_families_are_the_papers_ml1_tasks_and_ml10():
    names = plugins.registry().names("task_sampler")
    assert {f"metaworld-ml1-{t}" for t in ML1_TASKS} | {"metaworld-ml10"} <= set(names)
    assert ML1_TASKS == ("door-open", "basketball", "window-open", "pick-place", "button-press-topdown")
    cls = plugins.registry().get("task_sampler", "metaworld-ml1-door-open")
    assert cls.metric == "success" and cls.action_kinds == ("continuous",)


@pytest.mark.parametrize("task", ["door-open", pytest.param("basketball", marks=pytest.mark.slow),
                                  pytest.param("window-open", marks=pytest.mark.slow),
                                  pytest.param("pick-place", marks=pytest.mark.slow),
                                  pytest.param("button-press-topdown", marks=pytest.mark.slow)])
def test_ml1_train_and_test_goals_differ_and_match_the_split(metaworld, task):
    env_name = f"{task}-v3"
    s = sampler(f"metaworld-ml1-{task}", seed=3)
    sets = s.task_sets()
    assert list(sets) == ["train", "test"] and s.horizon == 500
    reference = metaworld.ML1(env_name, seed=3)
    env = s.make_env("continuous")
    for split, mw_tasks in (("train", reference.train_tasks), ("test", reference.test_tasks)):
        (dist,) = sets[split]
        assert dist.name == env_name and len(dist) == 50
        assert {t.values["split"] for t in dist.tasks} == {split}
        expected = rand_vecs(mw_tasks)
        for i in (0, 17, 49):  # the env takes the goal of the requested split and index
            env.set_task(dist.tasks[i])
            env.reset(seed=0)
            np.testing.assert_array_equal(env.active._last_rand_vec, expected[i])
    train, test = rand_vecs(reference.train_tasks), rand_vecs(reference.test_tasks)
    assert not any(np.allclose(a, b) for a in train for b in test)  # no test goal is a training goal


@pytest.mark.slow  # building ML10's 750 goals takes Meta-World about 8 s
def test_ml10_splits_are_ten_train_and_five_held_out_classes(metaworld):
    sets = sampler("metaworld-ml10").task_sets()
    assert {d.name for d in sets["train"]} == ML10_TRAIN and {d.name for d in sets["test"]} == ML10_TEST
    assert all(len(d) == 50 for d in (*sets["train"], *sets["test"]))
    for split, dists in sets.items():
        assert all(t.values["split"] == split and t.values["env"] == d.name for d in dists for t in d.tasks)


def test_benchmark_seed_fixes_the_goals_independently_of_the_run_seed(metaworld):
    a = sampler("metaworld-ml1-door-open", seed=1, benchmark_seed=0).task_sets()
    b = sampler("metaworld-ml1-door-open", seed=2, benchmark_seed=0).task_sets()
    c = sampler("metaworld-ml1-door-open", seed=3).task_sets()
    assert a == b and a != c


def test_tasks_change_only_at_trial_boundaries(metaworld):
    s = sampler("metaworld-ml1-door-open", horizon=10)
    venv = make_vec_env(s, s.task_sets()["train"], n_envs=1, action_kind="continuous", episodes_per_trial=2, seed=0)
    venv.reset()
    episodes = []  # (task, goal position, trial done) per episode
    for _ in range(80):
        target = venv.envs[0].unwrapped.active._target_pos.copy()
        _, _, dones, infos = venv.step(np.zeros((1, 4), dtype=np.float32))
        if dones[0]:
            episodes.append((infos[0]["task"], target, infos[0]["trial_done"]))
    assert [e[2] for e in episodes] == [False, True] * 4
    for first, second in zip(episodes[::2], episodes[1::2], strict=True):
        assert first[0] == second[0] and np.array_equal(first[1], second[1])
    assert len({e[0] for e in episodes}) == 4  # four trials, four goals


class ScriptedAgent:
    """Meta-World's scripted policy on the first ``k`` sub-envs, zero actions on the others."""

    def __init__(self, policy, k: int) -> None:
        self.policy, self.k = policy, k

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        actions = np.zeros((len(obs), 4), dtype=np.float32)
        for i in range(min(self.k, len(obs))):
            actions[i] = self.policy.get_action(obs[i])
        return actions, state


def test_success_is_recorded_at_any_step_and_counted_per_sub_env(metaworld):
    from metaworld.policies import SawyerButtonPressTopdownV3Policy

    s = sampler("metaworld-ml1-button-press-topdown", horizon=100)
    method_cls = plugins.registry().get("method", "none")
    method = method_cls(method_cls.config_model(), spec=spec_of(s, "continuous"))
    (dist,) = s.task_sets()["test"]
    # Four sub-envs on the same Meta-World env name; the first three are solved, the last is not.
    result = evaluate_distribution(ScriptedAgent(SawyerButtonPressTopdownV3Policy(), k=3), method, s, dist,
                                   action_kind="continuous", episodes=4, seed=0)
    assert result["success"] == 0.75
    assert len(set(result["tasks"])) == 4


def test_missing_metaworld_gives_a_one_line_install_hint(monkeypatch, capsys, tmp_path):
    monkeypatch.setitem(sys.modules, "metaworld", None)  # import metaworld now raises ImportError
    s = sampler("metaworld-ml10")
    with pytest.raises(ConfigError, match=r"pip install 'metazoo\[metaworld\]'"):
        s.task_sets()
    with pytest.raises(ConfigError, match="metaworld"):
        s.make_env("continuous")
    code = cli.main(["train", "--method", "none", "--agent", "sac", "--family", "metaworld-ml1-door-open",
                     "--run-dir", str(tmp_path / "run"), "--quiet"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and err.count("\n") == 0 and INSTALL_HINT in err and "Traceback" not in err


def test_plugin_import_does_not_import_metaworld():
    code = ("import sys, metazoo_metaworld.plugin; from metazoo import plugins; "
            "plugins.registry().get('task_sampler', 'metaworld-ml10'); assert 'metaworld' not in sys.modules")
    subprocess.run([sys.executable, "-c", code], check=True, timeout=60)


def check_results(results: dict, splits: list[str]) -> None:
    assert results["metric"] == "success" and list(results["regimes"]) == splits
    for r in results["regimes"].values():
        assert 0.0 <= r["success"] <= 1.0 and np.isfinite(r["mean"])
        assert all(0.0 <= e["success"] <= 1.0 for e in r["envs"].values())


@pytest.mark.parametrize(("method", "agent"), [("emerald", "sac"), ("none", "ppo")])
def test_smoke_ml1(metaworld, tmp_path, method, agent):
    check_results(smoke(tmp_path, method, agent, "metaworld-ml1-door-open"), ["train", "test"])


@pytest.mark.slow
# The oracle refuses Meta-World by design: its goals are not numeric task parameters (tests/test_oracle.py).
@pytest.mark.parametrize(("method", "agent"), [p for p in method_agent_pairs() if p[0] != "oracle"])
def test_smoke_every_method_and_agent_on_ml1(metaworld, tmp_path, method, agent):
    check_results(smoke(tmp_path, method, agent, "metaworld-ml1-door-open"), ["train", "test"])


@pytest.mark.slow
def test_smoke_ml10(metaworld, tmp_path):
    results = smoke(tmp_path, "emerald", "sac", "metaworld-ml10")
    check_results(results, ["train", "test"])
    assert set(results["regimes"]["train"]["envs"]) == ML10_TRAIN


def test_scripted_reference_opens_doors_through_the_evaluation_path(metaworld):
    from metazoo_metaworld.reference import scripted_success

    results = scripted_success(sampler("metaworld-ml1-door-open", horizon=200), episodes=2)
    assert list(results) == ["train", "test"]
    assert all(r["door-open-v3"]["episodes"] == 2 for r in results.values())
    assert max(r["door-open-v3"]["success"] for r in results.values()) > 0


def test_scripted_reference_refuses_a_family_without_success(capsys):
    from metazoo_metaworld.reference import main

    assert main(["--family", "pendulum"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "metaworld-*" in err


def test_the_stage_probe_tells_an_opened_door_from_a_hand_that_never_pulls(metaworld):
    from metazoo_metaworld.reference import STAGES, ScriptedPolicyAgent, scripted_policy, stages

    class StandStill:
        def predict(self, obs, state=None, episode_start=None, deterministic=True):
            return np.zeros((len(obs), 4), dtype=np.float32), state

    family = sampler("metaworld-ml1-door-open", horizon=200)
    none = plugins.registry().get("method", "none")
    method = none(none.config_model(), spec=spec_of(family, "continuous"))
    opened = stages(lambda name: ScriptedPolicyAgent(scripted_policy(name)), method, family, episodes=2)
    still = stages(lambda _: StandStill(), method, family, episodes=2)
    assert list(opened) == list(still) == ["train", "test"]
    for regime in opened:
        assert set(opened[regime]) == {"success", *STAGES}
        assert opened[regime]["in place"] > 0.9 and opened[regime]["reach"] > 0.9
        assert still[regime]["success"] == 0.0 and still[regime]["in place"] < 0.1
        assert still[regime]["reach"] < opened[regime]["reach"]
