"""The shared history mechanism: online windows, sample-time windows, and the windowed replay buffer."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch
from stable_baselines3 import SAC
from stable_baselines3.common.logger import configure
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from stable_baselines3.sac.policies import SACPolicy

from metazoo import plugins
from metazoo.envs import make_vec_env, spec_of
from metazoo.history import HistoryBuffer, window_indices
from metazoo.interfaces import EnvSpec
from metazoo.sequences import WindowLayout, WindowObservation, WindowReplayBuffer, WindowSACPolicy, shared_rows


def test_history_buffer_keeps_last_h_in_order_and_resets_per_env():
    spec = EnvSpec(obs_dim=1, action_dim=1, action_kind="continuous", horizon=10)
    hist = HistoryBuffer(num_envs=2, length=3, spec=spec)
    for t in range(5):
        hist.push(np.full((2, 1), t), np.zeros((2, 1)), np.full(2, 10.0 * t), np.full((2, 1), t + 1))
    window, mask = hist.window()
    assert mask.tolist() == [[1, 1, 1], [1, 1, 1]]
    assert window[0, :, 0].tolist() == [2, 3, 4]  # the three newest, oldest first
    assert window[0, :, 2].tolist() == [20, 30, 40]
    hist.reset(np.array([False, True]))
    hist.push(np.full((2, 1), 7), np.zeros((2, 1)), np.zeros(2), np.zeros((2, 1)))
    window, mask = hist.window()
    assert mask[1].tolist() == [1, 0, 0] and window[1, 0, 0] == 7 and not window[1, 1:].any()
    assert window[0, :, 0].tolist() == [3, 4, 7]


def test_window_indices_stop_at_history_start_and_exclude_the_transition_itself():
    idx, mask = window_indices(np.array([5, 12, 3]), np.array([0, 10, 3]), length=4)
    assert idx[0].tolist() == [1, 2, 3, 4] and mask[0].tolist() == [1, 1, 1, 1]
    assert idx[1][:2].tolist() == [10, 11] and mask[1].tolist() == [1, 1, 0, 0]
    assert mask[2].tolist() == [0, 0, 0, 0]


@pytest.fixture()
def cartpole():
    sampler = plugins.registry().get("task_sampler", "cartpole")(
        plugins.registry().get("task_sampler", "cartpole").config_model()
    )
    return sampler, spec_of(sampler, "continuous")


def test_window_observation_holds_only_past_transitions_and_resets_at_episode_end(cartpole):
    sampler, spec = cartpole
    venv = WindowObservation(make_vec_env(sampler, sampler.task_sets()["train"], n_envs=1,
                                          action_kind="continuous", seed=0), spec, length=4)
    layout = venv.layout
    obs = venv.reset()
    assert layout.split(__import__("torch").as_tensor(obs))[2].sum() == 0  # empty history at the start
    rng = np.random.default_rng(0)
    prev_raw = obs[:, : spec.obs_dim].copy()
    for _ in range(60):
        action = rng.uniform(-1, 1, size=(1, 1)).astype(np.float32)
        obs, reward, done, info = venv.step(action)
        if done[0]:
            terminal = info[0]["terminal_observation"]
            assert terminal[-4:].sum() >= 1  # the terminal obs still sees its episode
            assert obs[0, -4:].sum() == 0  # a new episode starts with an empty window
        else:
            window = obs[0, spec.obs_dim: spec.obs_dim + 4 * spec.transition_dim].reshape(4, -1)
            count = int(obs[0, -4:].sum())
            last = window[count - 1]
            assert np.allclose(last[: spec.obs_dim], prev_raw[0])  # newest row is the step just taken
            assert np.isclose(last[spec.obs_dim + 1], reward[0])
        prev_raw = obs[:, : spec.obs_dim].copy()


def test_window_replay_buffer_rebuilds_exactly_what_the_policy_saw(cartpole):
    sampler, spec = cartpole
    n_envs, length = 2, 5
    venv = WindowObservation(make_vec_env(sampler, sampler.task_sets()["train"], n_envs=n_envs,
                                          action_kind="continuous", seed=1), spec, length=length)
    layout = WindowLayout.of(spec, length)
    buffer = WindowReplayBuffer(200, venv.observation_space, venv.action_space, "cpu", n_envs=n_envs,
                                layout=layout)
    rng = np.random.default_rng(1)
    obs = venv.reset()
    seen_obs, seen_next = [], []
    for _ in range(80):
        action = rng.uniform(-1, 1, size=(n_envs, 1)).astype(np.float32)
        new_obs, reward, done, infos = venv.step(action)
        next_obs = new_obs.copy()
        for i in np.flatnonzero(done):
            next_obs[i] = infos[i]["terminal_observation"]
        buffer.add(obs, next_obs, action, reward, done, infos)  # low=-1, high=1: scaled == env action
        seen_obs.append(obs.copy())
        seen_next.append(next_obs.copy())
        obs = new_obs
    assert buffer.observations.shape[-1] == spec.obs_dim  # no window stored per transition
    np.random.seed(3)
    inds = np.arange(80)
    samples = buffer._get_samples(inds)
    np.random.seed(3)
    envs = np.random.randint(0, high=n_envs, size=(80,))
    expected = np.stack([seen_obs[t][e] for t, e in zip(inds, envs, strict=True)])
    expected_next = np.stack([seen_next[t][e] for t, e in zip(inds, envs, strict=True)])
    assert np.allclose(samples.observations.numpy(), expected, atol=1e-6)
    assert np.allclose(samples.next_observations.numpy(), expected_next, atol=1e-6)


class _LinearExtractor(BaseFeaturesExtractor):
    """A features extractor with weights, standing in for a recurrent one."""

    def __init__(self, observation_space: gym.spaces.Box) -> None:
        super().__init__(observation_space, features_dim=4)
        self.net = torch.nn.Linear(observation_space.shape[0], 4)

    def forward(self, observations: torch.Tensor) -> torch.Tensor:
        return torch.tanh(self.net(observations))


def _sac_after_updates(policy: type, steps: int = 3) -> dict[str, torch.Tensor]:
    model = SAC(policy, gym.make("Pendulum-v1"), seed=3, batch_size=16, learning_starts=0, device="cpu",
                policy_kwargs={"net_arch": [8], "features_extractor_class": _LinearExtractor})
    rng = np.random.default_rng(0)
    for _ in range(64):
        obs, nxt = rng.normal(size=(1, 3)), rng.normal(size=(1, 3))
        model.replay_buffer.add(obs, nxt, rng.uniform(-2, 2, size=(1, 1)), rng.normal(size=1), np.zeros(1), [{}])
    model.set_logger(configure(None, []))
    np.random.seed(0)
    model.train(gradient_steps=steps, batch_size=16)
    return {k: v.clone() for k, v in model.policy.state_dict().items()}


def test_window_critic_updates_exactly_like_sb3s_critic_and_skips_the_dead_backward():
    plain, windowed = _sac_after_updates(SACPolicy), _sac_after_updates(WindowSACPolicy)
    assert plain.keys() == windowed.keys()
    for key in plain:
        torch.testing.assert_close(windowed[key], plain[key], rtol=0, atol=1e-6, msg=key)
    critic = WindowSACPolicy(gym.spaces.Box(-1, 1, (3,)), gym.spaces.Box(-1, 1, (1,)), lambda _: 1e-3,
                             net_arch=[8], features_extractor_class=_LinearExtractor).critic
    actions = torch.zeros(5, 1, requires_grad=True)
    q, _ = critic(torch.ones(5, 3), actions)
    q.sum().backward()
    assert actions.grad is not None and critic.features_extractor.net.weight.grad is None
    critic(torch.ones(5, 3), torch.zeros(5, 1))[0].sum().backward()  # the critic loss still trains it
    assert critic.features_extractor.net.weight.grad.abs().sum() > 0


def _counting_obs(layout: WindowLayout, steps: np.ndarray, count: np.ndarray) -> np.ndarray:
    """Windowed observations of a chain whose state at step t is t: the window holds steps t-c, ..., t-1."""
    window = np.zeros((len(steps), layout.length, layout.row_dim), dtype=np.float32)
    for i, (t, c) in enumerate(zip(steps, count, strict=True)):
        past = np.arange(t - c, t, dtype=np.float32)
        window[i, :c] = np.stack([past, np.zeros(c), past, past + 1], axis=1)  # rows (s, a, r, s')
    mask = (np.arange(layout.length)[None, :] < count[:, None]).astype(np.float32)
    return layout.join(steps[:, None].astype(np.float32), window, mask)


def test_window_replay_buffer_windows_never_cross_pos_after_the_ring_wraps():
    spec = EnvSpec(obs_dim=1, action_dim=1, action_kind="continuous", horizon=1000)
    layout, size, total = WindowLayout.of(spec, 4), 7, 23
    box = gym.spaces.Box(-1.0, 1.0, (1,), dtype=np.float32)
    buffer = WindowReplayBuffer(size, layout.space(), box, "cpu", n_envs=1, layout=layout)
    for t in range(total):  # one endless episode: every window is full once 4 steps have passed
        now, after = np.array([t]), np.array([t + 1])
        buffer.add(_counting_obs(layout, now, np.minimum(now, 4)), _counting_obs(layout, after, np.minimum(after, 4)),
                   np.zeros((1, 1)), np.array([float(t)]), np.zeros(1), [{}])
    assert buffer.full and buffer.pos == total % size
    oldest = total - size  # the step held at position pos
    samples = buffer._get_samples(np.arange(size))
    for obs, kind in ((samples.observations, "obs"), (samples.next_observations, "next")):
        state, window, mask = layout.split(obs)
        for i in range(size):
            t = int(state[i, 0])
            rows = window[i, mask[i] > 0, 0].numpy()
            first = max(t - 4, oldest)  # a window starts no earlier than the oldest stored transition
            assert rows.tolist() == list(range(first, t)), (kind, i, t, rows)
            assert mask[i].tolist() == [1.0] * (t - first) + [0.0] * (4 - t + first)


@pytest.mark.parametrize("action_space", [gym.spaces.Box(-2.0, 2.0, (2,), dtype=np.float32), gym.spaces.Discrete(3)])
def test_window_replay_buffer_gathers_the_windows_that_the_per_window_rebuild_gives(action_space):
    discrete = isinstance(action_space, gym.spaces.Discrete)
    spec = EnvSpec(obs_dim=3, action_dim=3 if discrete else 2, action_kind="discrete" if discrete else "continuous",
                   horizon=50)
    n_envs, h = 3, 5
    layout = WindowLayout.of(spec, h)
    buffer = WindowReplayBuffer(60, layout.space(), action_space, "cpu", n_envs=n_envs, layout=layout, share_rows=True)
    rng = np.random.default_rng(0)

    def windowed(count: np.ndarray) -> np.ndarray:
        mask = (np.arange(h)[None, :] < count[:, None]).astype(np.float32)
        return layout.join(rng.normal(size=(n_envs, 3)), rng.normal(size=(n_envs, h, layout.row_dim)), mask)

    count = np.zeros(n_envs, dtype=np.int64)
    for _ in range(33):  # 20 positions per env: the ring wraps
        ends = rng.random(n_envs) < 0.15
        after = np.minimum(count + 1, h)
        actions = rng.integers(0, 3, size=(n_envs, 1)) if discrete else rng.uniform(-1, 1, size=(n_envs, 2))
        buffer.add(windowed(count), windowed(after), actions, rng.normal(size=n_envs), ends, [{}] * n_envs)
        count = np.where(ends, 0, after)
    assert buffer.full and buffer.pos != 0
    inds = np.concatenate([np.arange(buffer.buffer_size), rng.integers(0, buffer.buffer_size, size=40)])
    np.random.seed(5)
    samples = buffer._get_samples(inds)
    np.random.seed(5)
    env = np.random.randint(0, high=n_envs, size=(len(inds),))
    older = buffer._stored_before(inds)
    for obs, last, counts in ((samples.observations, inds - 1, np.minimum(buffer.window_count[inds, env], older)),
                              (samples.next_observations, inds, np.minimum(buffer.next_window_count[inds, env],
                                                                           older + 1))):
        window, mask = buffer._windows(last, env, counts)  # rebuilt window by window from s, a, r, s'
        state, got_window, got_mask = (t.numpy() for t in layout.split(obs))
        assert np.array_equal(got_window, window) and np.array_equal(got_mask, mask)
        assert (mask.sum(axis=1) > 0).any() and (mask.sum(axis=1) < h).any()
        # The shared rows hold the same windows: the rows their masks mark, in order.
        shared, which = shared_rows(obs)
        rows, marks = shared.rows.numpy(), shared.masks[which].numpy()
        for i in range(len(inds)):
            assert np.array_equal(rows[i][marks[i] > 0], window[i, : int(counts[i])])
    expected_states = buffer.observations[inds, env]
    assert np.array_equal(layout.split(samples.observations)[0].numpy(), expected_states)


def test_window_replay_buffer_pickled_with_or_without_its_zero_row_samples_the_same_windows():
    spec = EnvSpec(obs_dim=1, action_dim=1, action_kind="continuous", horizon=1000)
    layout = WindowLayout.of(spec, 4)
    box = gym.spaces.Box(-1.0, 1.0, (1,), dtype=np.float32)
    buffer = WindowReplayBuffer(20, layout.space(), box, "cpu", n_envs=2, layout=layout, share_rows=True)
    for t in range(6):
        now, after = np.array([t, t]), np.array([t + 1, t + 1])
        buffer.add(_counting_obs(layout, now, np.minimum(now, 4)), _counting_obs(layout, after, np.minimum(after, 4)),
                   np.zeros((2, 1)), np.array([float(t), -float(t)]), np.zeros(2), [{}, {}])
    state = buffer.__getstate__()
    older = dict(state, _transitions=buffer.transitions.copy())  # the layout of buffers saved by earlier versions
    inds = np.arange(6)
    np.random.seed(2)
    expected = buffer._get_samples(inds)
    for restored_state in (state, older):
        restored = WindowReplayBuffer.__new__(WindowReplayBuffer)
        restored.__setstate__(dict(restored_state))
        np.random.seed(2)
        got = restored._get_samples(inds)
        assert np.array_equal(got.observations.numpy(), expected.observations.numpy())
        assert np.array_equal(got.next_observations.numpy(), expected.next_observations.numpy())
        assert np.array_equal(shared_rows(got.observations)[0].rows.numpy(),
                              shared_rows(expected.observations)[0].rows.numpy())
        assert not restored._row_store()[-1].any()
