"""The plugin's own tests, written with metazoo's testing kit (its fixtures load automatically)."""

from metazoo_example.family import GoalOneD
from metazoo_example.method import ContextMean

from metazoo.apps.testing import check_method, check_task_sampler


def test_family_contract():
    check_task_sampler(GoalOneD)


def test_method_contract():
    check_method(ContextMean, agent="ppo", action_kind="discrete")


def test_registered_and_trains(metazoo_cli, tmp_path):
    code, out, _ = metazoo_cli("list")
    assert code == 0 and "context-mean" in out and "goal-1d" in out
    code, _, err = metazoo_cli("train", "--method", "context-mean", "--agent", "ppo", "--family", "goal-1d",
                               "--run-dir", str(tmp_path / "run"), "--quiet", "--set", "experiment.total_steps=256",
                               "--set", "experiment.eval_episodes=1", "--set", "agent.n_envs=2",
                               "--set", "agent.n_steps=64")
    assert code == 0, err
