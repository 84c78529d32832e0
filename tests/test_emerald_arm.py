"""EMERALD's ARM on a small two-task problem where the tasks differ only in dynamics.

The state is (p, q). Task +1 moves p up by 0.5 per step, task -1 down (p wraps around in [-2, 2));
q follows the action in both. The reward, the same function in both tasks, is the progress of p plus
a slowly varying sin(4 q'):
predicting it needs the task, and the previous step's reward is a good guess of the next one. An ARM
whose z comes from each sample's own trailing window can pass that guess through z (the shortcut
the paper's Algorithm 1 rules out); with the paper's context z can only carry the task.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch
from metazoo_emerald.config import EmeraldConfig
from metazoo_emerald.diagnose import shortcut_losses
from metazoo_emerald.method import Emerald
from metazoo_emerald.networks import EmeraldARM, LSTMEncoder, LSTMEncoderConfig

from metazoo.datasets import TransitionDataset
from metazoo.errors import MetazooError
from metazoo.interfaces import EnvSpec, Task

SPEC = EnvSpec(obs_dim=2, action_dim=1, action_kind="continuous", horizon=20)
H = 8


def two_task_dataset(n_episodes: int = 40, horizon: int = 20, seed: int = 0) -> TransitionDataset:
    rng = np.random.default_rng(seed)
    cols: dict[str, list] = {k: [] for k in ("obs", "actions", "rewards", "next_obs", "task", "start")}
    for ep in range(n_episodes):
        direction = 1.0 if ep % 2 == 0 else -1.0
        s = rng.uniform(-1, 1, size=2) * [2, 1]
        start = len(cols["obs"])
        for _ in range(horizon):
            a = rng.uniform(-1, 1)
            p_next = (s[0] + 0.5 * direction + 2) % 4 - 2  # p wraps: its value alone does not give the task
            s_next = np.array([p_next, np.clip(s[1] + 0.1 * a, -1, 1)])
            reward = ((p_next - s[0] + 2) % 4 - 2) + np.sin(4 * s_next[1])
            for key, value in (("obs", s), ("actions", [a]), ("rewards", reward), ("next_obs", s_next),
                               ("task", ep % 2), ("start", start)):
                cols[key].append(value)
            s = s_next
    n = len(cols["obs"])
    return TransitionDataset(
        spec=SPEC, obs=np.asarray(cols["obs"], np.float32), actions=np.asarray(cols["actions"], np.float32),
        rewards=np.asarray(cols["rewards"], np.float32), next_obs=np.asarray(cols["next_obs"], np.float32),
        dones=np.zeros(n, bool), task=np.asarray(cols["task"]), start=np.asarray(cols["start"]),
        tasks=(Task.of("toy", d=1), Task.of("toy", d=-1)),
    )


def make(epochs: int = 20, **settings) -> Emerald:
    torch.manual_seed(0)
    config = EmeraldConfig(latent_dim=4, context_dim=4, hidden_dim=32, reward_hidden_dim=16, history_length=H,
                           learning_rate=3e-3, weight_decay=0.0, epochs=epochs, batch_size=64, context_groups=4,
                           **settings)
    return Emerald(config, spec=SPEC, seed=0)


@pytest.fixture(scope="module")
def data() -> TransitionDataset:
    return two_task_dataset()


@pytest.fixture(scope="module")
def trained(data) -> dict[str, tuple[Emerald, list[dict[str, float]]]]:
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # small networks: extra threads only wait on each other
    try:
        out = {}
        for name, settings in (("task", {}), ("trailing", {"context": "trailing"}),
                               ("agnostic", {"task_aware": False})):
            method = make(epochs=10 if name == "agnostic" else 20, **settings)
            out[name] = (method, method.fit(data))
        return out
    finally:
        torch.set_num_threads(threads)


def _loss_ratios(method: Emerald, data: TransitionDataset) -> tuple[float, float]:
    """The ARM's loss (transition + reward, policy-time windows) with the last row of each context swapped
    with another sample's of the same task, and with a context from the other task, over its own loss."""
    late = np.flatnonzero(np.arange(data.size) - data.start >= H)
    losses = shortcut_losses(method.arm, data, late, length=H, min_history=H, rng=np.random.default_rng(0))
    own = losses["own"]["model"]
    return losses["last row shuffled"]["model"] / own, losses["other task"]["model"] / own


def test_paper_context_carries_the_task_not_the_previous_step(trained, data):
    shuffled, other_task = _loss_ratios(trained["task"][0], data)
    assert abs(shuffled - 1) < 0.1
    assert other_task >= 2.0


def test_trailing_context_fails_the_same_test(trained, data):
    shuffled, other_task = _loss_ratios(trained["trailing"][0], data)
    assert not (abs(shuffled - 1) < 0.1 and other_task >= 2.0)
    assert shuffled > 2.0  # it reads r_{t-1} from the last row


def test_task_aware_arm_predicts_what_the_task_agnostic_one_cannot(trained, data):
    batch = data.batch(np.arange(data.size), H)
    with torch.no_grad():
        aware = float(trained["task"][0].arm.losses(batch)["reward"])
        agnostic = float(trained["agnostic"][0].arm.losses(batch)["reward"])
    assert agnostic > 0.2  # the progress +-0.5 is unknown without the task
    assert aware < 0.5 * agnostic


def test_every_loss_term_decreases(trained):
    history = trained["task"][1]
    for term in ("transition", "reward", "total"):
        assert history[-1][term] < history[0][term], (term, history[0][term], history[-1][term])


def test_phi_receives_gradients(data):
    method = make()
    method.arm.losses(next(data.batches(64, np.random.default_rng(0), length=H, context="task",
                                        groups=4)))["total"].backward()
    grads = [p.grad for p in method.arm.phi.parameters()]
    assert all(g is not None for g in grads)
    assert sum(float(g.abs().sum()) for g in grads) > 0


def test_released_code_option_detaches_phi(data):
    method = make(train_encoder=False)
    method.arm.losses(data.batch(np.arange(64, 128), length=H))["total"].backward()
    assert all(p.grad is None for p in method.arm.phi.parameters())


def test_detached_target_gives_psi_no_gradient_through_the_next_state(data):
    batch = data.batch(np.arange(64, 128), length=H)
    grads = {}
    for target in ("online", "detached"):
        method = make(target=target, beta=0.0, reward_weight=0.0)
        obs = batch["obs"].clone().requires_grad_(True)
        nxt = batch["next_obs"].clone().requires_grad_(True)
        method.arm.losses({**batch, "obs": obs, "next_obs": nxt})["total"].backward()
        grads[target] = (float(obs.grad.abs().sum()), nxt.grad)
    assert grads["online"][1] is not None and float(grads["online"][1].abs().sum()) > 0
    assert grads["detached"][1] is None and grads["detached"][0] > 0


def test_reconstruction_is_off_by_default_and_adds_its_weighted_term_when_on(data):
    batch = data.batch(np.arange(64, 128), length=H)
    paper = make()
    assert paper.arm.decoder is None and not any(k.startswith("decoder") for k in paper.arm.state_dict())
    assert set(paper.arm.losses(batch)) == {"total", "transition", "reward", "regulariser"}
    method = make(reconstruction_weight=2.0)
    torch.manual_seed(1)  # the regulariser's random pairs
    losses = method.arm.losses(batch)
    paper_part = losses["transition"] + losses["reward"] + method.config.beta * losses["regulariser"]
    assert float(losses["total"]) == pytest.approx(float(paper_part + 2.0 * losses["reconstruction"]), rel=1e-6)
    method.arm.zero_grad()
    losses["reconstruction"].backward()  # the decoder's error reaches psi: x is asked to keep the state
    assert float(method.arm.psi_skip.weight.grad.abs().sum()) > 0
    assert all(p.grad is None for p in method.arm.tau.parameters())  # and touches nothing else of the model


def test_standardisation_is_fitted_stored_and_applied_at_policy_time(trained, data):
    method = trained["task"][0]
    arm = method.arm
    assert torch.allclose(arm.obs_mean, torch.as_tensor(data.obs).mean(0))
    assert torch.allclose(arm.row_std, torch.as_tensor(data.rows()).std(0))
    state = method.state_dict()["arm"]
    assert {"obs_mean", "obs_std", "row_mean", "row_std"} <= set(state)
    fresh = make()
    fresh.load_state_dict(method.state_dict())
    batch = data.batch(np.arange(50, 90), H)
    with torch.no_grad():
        x = arm.represent(batch["obs"], batch["window"], batch["mask"])
        assert torch.allclose(fresh.arm.represent(batch["obs"], batch["window"], batch["mask"]), x)
        fresh.arm.obs_mean.zero_()
        fresh.arm.obs_std.fill_(1.0)
        assert not torch.allclose(fresh.arm.represent(batch["obs"], batch["window"], batch["mask"]), x)


def test_change_input_gives_phi_the_state_change_standardised(data):
    method = make(context_input="change")
    arm = method.arm
    rows = torch.as_tensor(data.rows())
    arm.set_normalisation(torch.as_tensor(data.obs), rows)
    change = rows[:, -2:] - rows[:, :2]
    assert torch.allclose(arm.row_std[-2:], change.std(0)) and torch.allclose(arm.row_mean[:-2], rows[:, :-2].mean(0))
    batch = data.batch(np.arange(50, 90), H)
    window, mask = batch["window"], batch["mask"]
    expected = torch.cat([window[..., :-2], window[..., -2:] - window[..., :2]], dim=-1)
    with torch.no_grad():
        z = arm.task_embedding(window, mask)
        assert torch.allclose(z, arm.phi((expected - arm.row_mean) / arm.row_std * mask.unsqueeze(-1), mask))
        # the paper's rows: phi reads [s, a, r, s'] as they are
        paper = make()
        paper.arm.load_state_dict(arm.state_dict())
        assert not torch.allclose(paper.arm.task_embedding(window, mask), z)


def test_mean_readout_averages_the_hidden_states_of_the_valid_rows_only():
    torch.manual_seed(0)
    encoder = LSTMEncoder(LSTMEncoderConfig(hidden_dim=6, output_dim=3, readout="mean"), input_dim=4)
    window = torch.randn(3, 5, 4)
    mask = torch.tensor([[1, 1, 1, 0, 0], [1, 1, 1, 1, 1], [0, 0, 0, 0, 0]], dtype=torch.float32)
    window[2] = 0.0  # an empty history is zero rows; row 0's padding is left random: the mask alone must drop it
    with torch.no_grad():
        z = encoder(window, mask)
        out, _ = encoder.lstm(window)
        assert torch.allclose(z[0], encoder.head(out[0, :3].mean(0)), atol=1e-6)
        assert torch.allclose(z[1], encoder.head(out[1].mean(0)), atol=1e-6)
        assert torch.allclose(z[2], encoder.head(out[2, 0]), atol=1e-6)  # empty history: the one zero row
        last = LSTMEncoder(LSTMEncoderConfig(hidden_dim=6, output_dim=3), input_dim=4)
        last.load_state_dict(encoder.state_dict())
        assert torch.allclose(last(window, mask)[0], encoder.head(out[0, 2]), atol=1e-6)
    arm = EmeraldARM(EmeraldConfig(phi_readout="mean"), spec=SPEC)
    assert arm.phi.config.readout == "mean"


def test_standardised_policy_input_is_x_shifted_and_scaled_by_its_offline_statistics(trained, data):
    method = trained["task"][0]
    mean, std = method.x_stats
    everything = data.batch(np.arange(data.size), H)
    with torch.no_grad():
        x = method.arm.represent(everything["obs"], everything["window"], everything["mask"])
    assert torch.allclose(mean, x.mean(0), atol=1e-5) and torch.allclose(std, x.std(0), atol=1e-5)
    fresh = make(policy_input="standardised")
    fresh.load_state_dict(method.state_dict())  # the statistics travel with the checkpoint
    assert all(torch.equal(a, b) for a, b in zip(fresh.x_stats, method.x_stats, strict=True))
    older = {k: v for k, v in method.state_dict().items() if k != "x_stats"}
    fresh.load_state_dict(older)
    with pytest.raises(MetazooError, match="policy_input=raw"):
        fresh.wrap_env(None, training=True)


def test_arm_observation_standardises_what_the_policy_sees():
    from metazoo.apps.testing import fake_dataset, fake_spec, fake_vec_env
    from metazoo.envs import ARMObservation

    spec = fake_spec()
    method = Emerald(EmeraldConfig(history_length=H, epochs=1, batch_size=16, context_groups=2), spec=spec, seed=0)
    method.fit(fake_dataset(steps=64))
    mean, std = method.x_stats
    raw, scaled = (ARMObservation(fake_vec_env(seed=3), method.arm, spec, length=H, standardise=stats)
                   for stats in (None, (mean, std)))
    first = [env.reset() for env in (raw, scaled)]
    np.testing.assert_allclose(first[1], (first[0] - mean.numpy()) / std.numpy(), rtol=1e-5, atol=1e-6)
    action = np.zeros((2, spec.action_dim), dtype=np.float32)
    after = [env.step(action)[0] for env in (raw, scaled)]
    np.testing.assert_allclose(after[1], (after[0] - mean.numpy()) / std.numpy(), rtol=1e-5, atol=1e-6)
