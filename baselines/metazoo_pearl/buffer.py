"""PEARL's task contexts for SAC: batches drawn trial by trial, each trial's context sampled from its data.

oyster trains on a meta-batch of tasks: for each task it samples the RL transitions and, separately, a
context of ``embedding_batch_size`` transitions from that task's recent data, infers one posterior per
task and shares it by all of the task's transitions (``PEARLSoftActorCritic._do_training``). metazoo draws
a new task for every trial, so a trial's stored transitions are its task's data. ``TrialReplayBuffer``
splits each batch into ``context_groups`` trials: it picks one uniform sample per group (a trial is thus
picked in proportion to its stored length), draws the group's samples uniformly from that trial, which
keeps every transition's chance of being sampled what it is in SB3's uniform buffer, and draws the
group's ``context_size`` context transitions uniformly, with replacement, from the same trial. The
sampled observations carry the contexts (``task_contexts``); their windows stay the trailing ones the
policy acted on.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3.common.type_aliases import ReplayBufferSamples
from stable_baselines3.common.vec_env import VecNormalize

from metazoo.sequences import WindowLayout, WindowReplayBuffer


@dataclass(frozen=True)
class TaskContexts:
    """The contexts of a batch sampled trial by trial.

    ``rows`` (G, C, row_dim): each group's context transitions ``[s, a, r, s']``, every one valid; ``mask``
    (G, C) ones; ``group`` (B,) the group of each sampled transition; ``kl_share`` (B,) one over the size of
    that group, so that summing a per-sample quantity times it sums it once per context (oyster sums the KL
    over its meta-batch's tasks).
    """

    rows: torch.Tensor
    mask: torch.Tensor
    group: torch.Tensor
    kl_share: torch.Tensor


#: The attribute of a sampled observation tensor that holds its batch's ``TaskContexts``.
_CONTEXTS = "_pearl_task_contexts"


def task_contexts(observations: torch.Tensor) -> TaskContexts | None:
    """The ``TaskContexts`` of a batch sampled by ``TrialReplayBuffer``; None for any other tensor."""
    return getattr(observations, _CONTEXTS, None)


class TrialReplayBuffer(WindowReplayBuffer):
    """A ``WindowReplayBuffer`` that knows each stored transition's trial and samples batches trial by trial.

    A trial starts wherever a transition's window is empty (``WindowObservation`` empties it at every
    trial). Trials are numbered as they start; the buffer keeps, per trial, the add counts of its first and
    last transitions, so a trial's stored part is a contiguous run of positions of one env even after the
    ring has wrapped over its oldest transitions.
    """

    def __init__(self, buffer_size: int, observation_space: gym.spaces.Space, action_space: gym.spaces.Space,
                 device: torch.device | str = "auto", n_envs: int = 1, optimize_memory_usage: bool = False,
                 handle_timeout_termination: bool = True, *, layout: WindowLayout, context_groups: int) -> None:
        super().__init__(buffer_size, observation_space, action_space, device, n_envs, optimize_memory_usage,
                         handle_timeout_termination, layout=layout)
        if context_groups < 1:
            raise ValueError("context_groups must be at least 1")
        self.context_groups = context_groups
        self.trial_of = np.zeros((self.buffer_size, self.n_envs), dtype=np.int64)
        self.trial_first = np.zeros(0, dtype=np.int64)  # add count of each trial's first transition
        self.trial_last = np.zeros(0, dtype=np.int64)  # ... and of its latest one
        self.added = 0
        self._open = np.zeros(self.n_envs, dtype=np.int64)  # each env's current trial

    def add(self, obs: np.ndarray, next_obs: np.ndarray, action: np.ndarray, reward: np.ndarray, done: np.ndarray,
            infos: list[dict[str, Any]]) -> None:
        pos = self.pos
        super().add(obs, next_obs, action, reward, done, infos)
        starts = np.flatnonzero(self.window_count[pos] == 0)  # the first transition of a run starts a trial too
        if len(starts):
            self._open[starts] = len(self.trial_first) + np.arange(len(starts))
            self.trial_first = np.append(self.trial_first, np.full(len(starts), self.added))
            self.trial_last = np.append(self.trial_last, np.full(len(starts), self.added))
        self.trial_of[pos] = self._open
        self.trial_last[self._open] = self.added
        self.added += 1

    def _get_samples(self, batch_inds: np.ndarray, env: VecNormalize | None = None) -> ReplayBufferSamples:
        size, groups = len(batch_inds), min(self.context_groups, len(batch_inds))
        anchor_env = np.random.randint(0, high=self.n_envs, size=groups)
        trials = self.trial_of[batch_inds[:groups], anchor_env]
        oldest = self.added - (self.buffer_size if self.full else self.pos)  # add count of the oldest stored row
        first = np.maximum(self.trial_first[trials], oldest)
        span = self.trial_last[trials] - first + 1
        group = np.arange(size) % groups
        times = first[group] + (np.random.random(size) * span[group]).astype(np.int64)
        samples = self._samples_at(times % self.buffer_size, anchor_env[group])
        context = first[:, None] + (np.random.random((groups, self.layout.length)) * span[:, None]).astype(np.int64)
        rows = self._gather(context % self.buffer_size, anchor_env[:, None])
        counts = np.bincount(group, minlength=groups)
        contexts = TaskContexts(
            rows=self.to_torch(rows, copy=False),
            mask=torch.ones(rows.shape[:2], device=self.device),
            group=torch.as_tensor(group, device=self.device),
            kl_share=self.to_torch((1.0 / counts[group]).astype(np.float32), copy=False),
        )
        setattr(samples.observations, _CONTEXTS, contexts)
        setattr(samples.next_observations, _CONTEXTS, contexts)
        return samples
