"""Windowed observations for methods whose networks read the history themselves.

Methods trained end to end by the RL loss (PEARL, RMF-RL, RNN-HN, Stacked, ...) let the policy see the
state *and* the window of past transitions. ``WindowObservation`` writes both into one flat vector::

    [ s (obs_dim) | window (H x row_dim, chronological, valid rows first) | mask (H) ]

and ``WindowLayout.split`` takes it apart again inside a features extractor. For off-policy agents,
``WindowReplayBuffer`` stores each transition once, with the length of its window, and rebuilds the
windowed observations when a batch is sampled: memory per transition does not grow with H.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.policies import ContinuousCritic
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from stable_baselines3.common.type_aliases import ReplayBufferSamples
from stable_baselines3.common.vec_env import VecEnv, VecNormalize
from stable_baselines3.sac.policies import SACPolicy

from metazoo.envs import HistoryVecEnv
from metazoo.history import transition_rows
from metazoo.interfaces import EnvSpec


def parameter_versions(module: torch.nn.Module) -> tuple[int, ...]:
    """The version counters of ``module``'s parameters, for results kept while the weights stay the same.

    In-place changes (a default Adam step, ``load_state_dict``, ``add_``) bump them; fused Adam does not, so
    a cache keyed on them must also be dropped by a step hook on the optimiser that trains ``module``.
    """
    return tuple(param._version for param in module.parameters())


@dataclass(frozen=True)
class WindowLayout:
    """Where the state, the window and the mask sit in a windowed observation."""

    obs_dim: int
    length: int
    row_dim: int

    @classmethod
    def of(cls, spec: EnvSpec, length: int) -> WindowLayout:
        return cls(spec.obs_dim, length, spec.transition_dim)

    @property
    def size(self) -> int:
        return self.obs_dim + self.length * self.row_dim + self.length

    def space(self) -> gym.spaces.Box:
        return gym.spaces.Box(-np.inf, np.inf, shape=(self.size,), dtype=np.float32)

    def join(self, obs: np.ndarray, window: np.ndarray, mask: np.ndarray) -> np.ndarray:
        """Flat float32 observations ``[s | window | mask]``, written in one pass into a new array."""
        n = len(obs)
        return np.concatenate([np.asarray(obs).reshape(n, -1), window.reshape(n, -1), mask.reshape(n, -1)], axis=1,
                              dtype=np.float32)

    def split(self, flat: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """(state (B, obs_dim), window (B, H, row_dim), mask (B, H)) views of a batch of observations."""
        o, w = self.obs_dim, self.length * self.row_dim
        window = flat[:, o:o + w].reshape(len(flat), self.length, self.row_dim)
        return flat[:, :o], window, flat[:, o + w:]


class WindowObservation(HistoryVecEnv):
    """Observations become ``[s | window | mask]`` (see ``WindowLayout``)."""

    def __init__(self, venv: VecEnv, spec: EnvSpec, *, length: int, reset_on: str = "trial") -> None:
        self.layout = WindowLayout.of(spec, length)
        super().__init__(venv, spec, length=length, reset_on=reset_on, observation_space=self.layout.space())

    def observe(self, obs: np.ndarray) -> np.ndarray:
        return self.layout.join(obs, self.history.rows, self.history.mask)  # the history's live windows, copied once


@dataclass(frozen=True, eq=False)
class SharedRows:
    """The rows that a sampled batch's windows of s and of s' are both cut from, stored once.

    Row ``j`` of ``rows`` (B, H + 1, row_dim) is the transition ``H - j`` steps before the sampled one
    (``j = H``: the sampled transition itself); ``masks[0]`` (B, H + 1) marks the rows of the window of s,
    ``masks[1]`` those of s'. A permutation-invariant encoder (PEARL's) gets both posteriors from one pass
    over ``rows``; masked rows hold other transitions, not zeros, so they must be masked out.
    """

    rows: torch.Tensor
    masks: torch.Tensor


#: The attribute of a sampled observation tensor that holds ``(SharedRows, 0 for s or 1 for s')``.
_SHARED = "_window_shared_rows"


def shared_rows(observations: torch.Tensor) -> tuple[SharedRows, int] | None:
    """The ``SharedRows`` a batch of observations sampled by ``WindowReplayBuffer(share_rows=True)`` was
    built from and which of its windows the batch holds (0: s, 1: s'); None for any other tensor."""
    return getattr(observations, _SHARED, None)


class WindowReplayBuffer(ReplayBuffer):
    """An SB3 replay buffer for windowed observations that stores each transition once, with its window's length.

    Pass it to an off-policy agent with ``algo_kwargs={"replay_buffer_class": WindowReplayBuffer,
    "replay_buffer_kwargs": {"layout": layout}}``. Windows are rebuilt from the stored transitions of
    the same env, so a sampled observation equals the one the policy saw when acting, except that once
    the ring has wrapped a window holds only transitions still stored (its overwritten oldest rows are
    dropped, never replaced by the newest data). Each transition's row ``[s, a, r, s']`` is built once,
    when it is added (``transitions``), so sampling the windows of s and s' is one gather of stored rows.
    With ``share_rows=True`` the sampled observation tensors also carry the ``H + 1`` rows that both windows
    are cut from (``shared_rows``), for extractors that encode both in one pass.
    """

    def __init__(self, buffer_size: int, observation_space: gym.spaces.Space, action_space: gym.spaces.Space,
                 device: torch.device | str = "auto", n_envs: int = 1, optimize_memory_usage: bool = False,
                 handle_timeout_termination: bool = True, *, layout: WindowLayout, share_rows: bool = False) -> None:
        if optimize_memory_usage:
            raise ValueError("WindowReplayBuffer stores next observations itself; use optimize_memory_usage=False")
        self.layout = layout
        self.share_rows = share_rows
        state_space = gym.spaces.Box(-np.inf, np.inf, shape=(layout.obs_dim,), dtype=np.float32)
        super().__init__(buffer_size, state_space, action_space, device, n_envs, False, handle_timeout_termination)
        self.window_count = np.zeros((self.buffer_size, self.n_envs), dtype=np.int32)
        self.next_window_count = np.zeros((self.buffer_size, self.n_envs), dtype=np.int32)
        self._transitions: np.ndarray | None = None  # allocated by the first ``add``
        self._discrete = not isinstance(action_space, gym.spaces.Box)
        self._spec = EnvSpec(layout.obs_dim, self.action_dim if not self._discrete else int(action_space.n),
                             "discrete" if self._discrete else "continuous", 0)

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self.__dict__.setdefault("share_rows", False)
        # Pickled before rows were stored (built here once), or before the store was flat with its zero row.
        stored = state["_transitions"] if "_transitions" in state else self._rows(np.arange(self.buffer_size))
        if stored is not None and stored.ndim == 3:
            self._transitions = None
            self.transitions[:] = stored

    @property
    def transitions(self) -> np.ndarray:
        """The row ``[s, a, r, s']`` of every stored transition, (buffer_size, n_envs, row_dim): a view of
        ``_row_store``."""
        return self._row_store()[:-1].reshape(self.buffer_size, self.n_envs, -1)

    def _row_store(self) -> np.ndarray:
        """The stored rows, flat ((buffer_size * n_envs + 1), row_dim) with position-major order; the one extra
        last row stays zero, so that a gather can point masked entries at it instead of zeroing them after."""
        if self._transitions is None:
            self._transitions = np.zeros((self.buffer_size * self.n_envs + 1, self.layout.row_dim), dtype=np.float32)
        return self._transitions

    def _gather(self, positions: np.ndarray, env: np.ndarray, valid: np.ndarray | None = None) -> np.ndarray:
        """The stored rows at (``positions``, ``env``), broadcast together, with zeros where ``valid`` is False;
        one ``take`` of the flat store (several times cheaper than numpy's indexing by two index arrays)."""
        store = self._row_store()
        flat = positions * self.n_envs + env
        if valid is not None:
            flat = np.where(valid, flat, len(store) - 1)
        return store.take(flat, axis=0)

    def _counts(self, flat: np.ndarray) -> np.ndarray:
        return flat.reshape(self.n_envs, -1)[:, -self.layout.length:].sum(axis=1).round().astype(np.int32)

    def add(self, obs: np.ndarray, next_obs: np.ndarray, action: np.ndarray, reward: np.ndarray, done: np.ndarray,
            infos: list[dict[str, Any]]) -> None:
        o, pos = self.layout.obs_dim, self.pos
        self.window_count[pos] = self._counts(obs)
        self.next_window_count[pos] = self._counts(next_obs)
        states = np.asarray(obs).reshape(self.n_envs, -1)[:, :o]
        next_states = np.asarray(next_obs).reshape(self.n_envs, -1)[:, :o]
        super().add(states, next_states, action, reward, done, infos)
        self.transitions[pos] = self._rows(np.array([pos]))[0]

    def _env_actions(self, actions: np.ndarray) -> np.ndarray:
        """Stored actions are SB3's scaled ones in [-1, 1]; histories hold the env's own actions."""
        if self._discrete:
            return actions.reshape(-1)
        low, high = self.action_space.low, self.action_space.high
        return low + 0.5 * (actions + 1.0) * (high - low)

    def _rows_at(self, pos: np.ndarray, env: np.ndarray) -> np.ndarray:
        """The rows ``[s, a, r, s']`` (*pos.shape, row_dim) of the stored transitions at (``pos``, ``env``)."""
        o = self.layout.obs_dim
        return transition_rows(
            self.observations[pos, env].reshape(-1, o),
            self._env_actions(self.actions[pos, env].reshape(pos.size, -1)),
            self.rewards[pos, env].reshape(-1),
            self.next_observations[pos, env].reshape(-1, o),
            self._spec,
        ).reshape(*pos.shape, -1)

    def _rows(self, positions: np.ndarray) -> np.ndarray:
        """The rows (len(positions), n_envs, row_dim) of every env's stored transitions at ``positions``."""
        pos, env = np.meshgrid(positions, np.arange(self.n_envs), indexing="ij")
        return self._rows_at(pos, env)

    def _windows(self, last: np.ndarray, env: np.ndarray, count: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Windows of ``count`` transitions ending at position ``last`` (inclusive) of each env, rebuilt from the
        stored s, a, r and s' (for subclasses that store transitions without ``add``'s rows)."""
        pos, mask = self._window_positions(last, count)
        rows = self._rows_at(pos, np.broadcast_to(env[:, None], pos.shape))
        return rows * mask[:, :, None], mask

    def _window_positions(self, last: np.ndarray, count: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Buffer positions (*last.shape, H) of windows of ``count`` transitions ending at ``last``, and their
        masks (valid rows first)."""
        steps = np.arange(self.layout.length)
        positions = (last[..., None] - count[..., None] + 1 + steps) % self.buffer_size
        return positions, (steps < count[..., None]).astype(np.float32)

    def _stored_before(self, inds: np.ndarray) -> np.ndarray:
        """How many transitions older than position ``inds`` the buffer still holds.

        Once the ring has wrapped, position ``pos`` holds the oldest transition and ``pos - 1`` the
        newest: a window reaching back from just after ``pos`` would cross it into the newest data.
        """
        return (inds - self.pos) % self.buffer_size if self.full else inds

    def _counts_at(self, batch_inds: np.ndarray, env_indices: np.ndarray) -> np.ndarray:
        """The lengths (2, B) of the windows of s (ending just before each sampled transition) and of s'
        (ending at it)."""
        # Windows never cross ``pos``: the rows that were overwritten drop out of the window's oldest end.
        older = self._stored_before(batch_inds)
        return np.stack([np.minimum(self.window_count[batch_inds, env_indices], older),
                         np.minimum(self.next_window_count[batch_inds, env_indices], older + 1)])

    def _get_samples(self, batch_inds: np.ndarray, env: VecNormalize | None = None) -> ReplayBufferSamples:
        return self._samples_at(batch_inds, np.random.randint(0, high=self.n_envs, size=(len(batch_inds),)))

    def _samples_at(self, batch_inds: np.ndarray, env_indices: np.ndarray) -> ReplayBufferSamples:
        """The stored transitions at (``batch_inds``, ``env_indices``), with their windows."""
        counts = self._counts_at(batch_inds, env_indices)
        positions, masks = self._window_positions(np.stack([batch_inds - 1, batch_inds]), counts)
        windows = self._gather(positions, env_indices[:, None], masks > 0)  # (2, B, H, D): one gather for s and s'
        states = np.stack([self.observations[batch_inds, env_indices], self.next_observations[batch_inds, env_indices]])
        both = np.concatenate([states, windows.reshape(*masks.shape[:2], -1), masks], axis=2)
        dones = self.dones[batch_inds, env_indices] * (1 - self.timeouts[batch_inds, env_indices])
        data = (both[0], self.actions[batch_inds, env_indices], both[1], dones.reshape(-1, 1),
                self.rewards[batch_inds, env_indices].reshape(-1, 1))
        samples = ReplayBufferSamples(*(self.to_torch(x, copy=False) for x in data))
        if self.share_rows:
            self._attach(samples, batch_inds, env_indices, counts)
        return samples

    def _attach(self, samples: ReplayBufferSamples, batch_inds: np.ndarray, env_indices: np.ndarray,
                counts: np.ndarray) -> None:
        """Give the sampled observations the rows their windows were cut from (see ``SharedRows``)."""
        h = self.layout.length
        span = np.arange(h + 1)
        rows = self._gather((batch_inds[:, None] + span - h) % self.buffer_size, env_indices[:, None])
        last = np.array([[h - 1], [h]])
        masks = ((span >= last[:, :, None] + 1 - counts[:, :, None]) & (span <= last[:, :, None])).astype(np.float32)
        shared = SharedRows(self.to_torch(rows, copy=False), self.to_torch(masks, copy=False))
        setattr(samples.observations, _SHARED, (shared, 0))
        setattr(samples.next_observations, _SHARED, (shared, 1))


class WindowCritic(ContinuousCritic):
    """SAC's critic for features extractors that read windows: the actor loss skips the extractor's backward.

    SAC evaluates its critic three ways per update: the target on s' (no gradient), the critic on (s, a)
    from the buffer (the critic loss: gradient to every critic weight) and the critic on (s, a~pi(s)) for
    the actor loss, where only dQ/da is used; SB3 also backpropagates that loss through the critic's own
    features extractor into gradients that the critic's next ``zero_grad`` discards. With a recurrent
    extractor that dead backward is a third of an update; this critic computes the features without a
    graph whenever the actions carry a gradient, so the update is numerically the same and cheaper.
    A critic that shares its extractor with the actor keeps SB3's behaviour.
    """

    def forward(self, obs: torch.Tensor, actions: torch.Tensor) -> tuple[torch.Tensor, ...]:
        train_extractor = not self.share_features_extractor and not actions.requires_grad
        with torch.set_grad_enabled(train_extractor and torch.is_grad_enabled()):
            features = self.extract_features(obs, self.features_extractor)
        qvalue_input = torch.cat([features, actions], dim=1)
        return tuple(q_net(qvalue_input) for q_net in self.q_networks)


class WindowSACPolicy(SACPolicy):
    """SB3's SAC policy with ``WindowCritic`` as critic and critic target."""

    def make_critic(self, features_extractor: BaseFeaturesExtractor | None = None) -> WindowCritic:
        kwargs = self._update_features_extractor(self.critic_kwargs, features_extractor)
        return WindowCritic(**kwargs).to(self.device)
