"""The one history mechanism every method shares (DESIGN §7).

Two halves:

- ``HistoryBuffer``: per-env windows of the last H transitions (s, a, r, s') for a vector env, used
  online and written in place. Windows are chronological, valid rows first, zero rows after, with a mask.
- ``window_indices``: the same windows built at sample time from transitions stored once in flat
  arrays (offline datasets, replay buffers), so memory per transition does not grow with H.

Both hold past transitions only: the window that goes with the transition at step t ends at t-1.

Row layout
----------
One transition is one float32 row of width ``EnvSpec.transition_dim = 2 * obs_dim + action_dim + 1``,
with ``O = obs_dim`` and ``A = action_dim``:

| columns              | holds                                                              |
|----------------------|--------------------------------------------------------------------|
| ``[0, O)``           | s, the observation the action was taken in (flattened)             |
| ``[O, O + A)``       | a: a one-hot vector of the ``A = n`` actions for a ``Discrete(n)``  |
|                      | space; for a ``Box`` space the action as sent to the env's step    |
| ``O + A``            | r, the raw env reward (no normalisation, no scaling)                |
| ``[O + A + 1, 2O + A + 1)`` | s', the next observation; on the last step of an episode the |
|                      | true final observation, not the first one of the next episode      |

Windows
-------
A window has ``H`` (``length``) rows: the last ``min(H, n)`` of the ``n`` transitions since the
history was last reset, oldest first, followed by zero rows; its mask is 1 on the real rows. When
more than ``H`` transitions have been seen, the oldest ones drop out (a sliding window of the most
recent ``H``).

When a history is emptied is the wrapper's ``reset_on`` (``metazoo.envs.HistoryVecEnv``), one of
``"episode"`` (at the end of every episode: CaDM, Stacked, the paper's Algorithm 2) or ``"trial"``
(when the env's task trial of ``episodes_per_trial`` episodes ends: VariBAD, RL2-style methods);
any other value is a ``ValueError``. A reset of the vector env empties every history.
"""

from __future__ import annotations

import numpy as np
import torch

from metazoo.interfaces import EnvSpec


def encode_actions(actions: np.ndarray, spec: EnvSpec) -> np.ndarray:
    """Actions as float rows: one-hot of width ``spec.action_dim`` if discrete, unchanged if continuous."""
    actions = np.asarray(actions)
    if spec.action_kind == "discrete":
        return np.eye(spec.action_dim, dtype=np.float32)[actions.reshape(-1).astype(np.int64)]
    return actions.reshape(len(actions), spec.action_dim).astype(np.float32)


def transition_rows(
    obs: np.ndarray, actions: np.ndarray, rewards: np.ndarray, next_obs: np.ndarray, spec: EnvSpec
) -> np.ndarray:
    """Rows ``[s, a, r, s']`` of width ``spec.transition_dim`` (the module's "Row layout"); rewards stay raw."""
    n = len(obs)
    return np.concatenate(
        [
            np.asarray(obs, dtype=np.float32).reshape(n, -1),
            encode_actions(actions, spec),
            np.asarray(rewards, dtype=np.float32).reshape(n, 1),
            np.asarray(next_obs, dtype=np.float32).reshape(n, -1),
        ],
        axis=1,
    )


class HistoryBuffer:
    """The last ``length`` transitions of each env of a vector env, kept as ready windows.

    ``rows`` (num_envs, H, D) and ``mask`` (num_envs, H) *are* the windows: each push writes its row in
    place after the valid ones (shifting a full window left by one first), so reading a window costs no
    gather and no copy. Both arrays are allocated once and never replaced, so views of them (numpy or
    ``torch.from_numpy``) stay live; ``window()`` and ``tensors()`` return copies.
    """

    def __init__(self, num_envs: int, length: int, spec: EnvSpec) -> None:
        if length < 1:
            raise ValueError("a history holds at least one transition")
        self.spec = spec
        self.length = length
        self.rows = np.zeros((num_envs, length, spec.transition_dim), dtype=np.float32)
        self.mask = np.zeros((num_envs, length), dtype=np.float32)
        self.count = np.zeros(num_envs, dtype=np.int64)
        self._envs = np.arange(num_envs)

    @property
    def num_envs(self) -> int:
        return len(self.rows)

    def reset(self, envs: np.ndarray | None = None) -> None:
        """Empty the histories of ``envs`` (a boolean mask or indices; all envs if None)."""
        idx = slice(None) if envs is None else envs
        self.rows[idx] = 0.0
        self.mask[idx] = 0.0
        self.count[idx] = 0

    def push(self, obs: np.ndarray, actions: np.ndarray, rewards: np.ndarray, next_obs: np.ndarray) -> None:
        """Append one transition to every env's history; a full window drops its oldest row."""
        rows = transition_rows(obs, actions, rewards, next_obs, self.spec)
        full = self.count == self.length
        if full.all():
            self.rows[:, :-1] = self.rows[:, 1:]
        elif full.any():
            shifted = np.flatnonzero(full)
            self.rows[shifted, :-1] = self.rows[shifted, 1:]
        slot = np.minimum(self.count, self.length - 1)
        self.rows[self._envs, slot] = rows
        self.mask[self._envs, slot] = 1.0
        self.count = np.minimum(self.count + 1, self.length)

    def window(self) -> tuple[np.ndarray, np.ndarray]:
        """Copies of the (num_envs, H, D) chronological windows, valid rows first, and their (num_envs, H) masks."""
        return self.rows.copy(), self.mask.copy()

    def tensors(self, device: str | torch.device = "cpu") -> tuple[torch.Tensor, torch.Tensor]:
        """``window()`` as tensors on ``device``."""
        return torch.tensor(self.rows, device=device), torch.tensor(self.mask, device=device)


def window_indices(index: np.ndarray, start: np.ndarray, length: int) -> tuple[np.ndarray, np.ndarray]:
    """Indices of the (at most ``length``) transitions before each ``index``, back to ``start``.

    ``index[i]`` is a transition's position in a flat store and ``start[i]`` the position where its
    history began (its episode or trial). Returns ``(idx, mask)`` of shape (B, length): rows are
    chronological, valid rows first; invalid slots point at ``index`` itself and are masked out.
    """
    index = np.asarray(index, dtype=np.int64)
    start = np.asarray(start, dtype=np.int64)
    count = np.minimum(index - start, length)
    first = index - count
    idx = first[:, None] + np.arange(length)[None, :]
    mask = np.arange(length)[None, :] < count[:, None]
    idx = np.where(mask, idx, index[:, None])
    return idx, mask.astype(np.float32)


def gather_windows(rows: np.ndarray, index: np.ndarray, start: np.ndarray, length: int) -> tuple[
    np.ndarray, np.ndarray
]:
    """Windows of ``rows`` (a flat (N, D) store) for the transitions at ``index``; zeros where masked."""
    idx, mask = window_indices(index, start, length)
    return rows[idx] * mask[:, :, None], mask
