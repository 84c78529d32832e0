"""Offline transition datasets: collected once, stored flat, windows built when a batch is drawn."""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass

import gymnasium as gym
import numpy as np
import torch

from metazoo.history import encode_actions, gather_windows, transition_rows
from metazoo.interfaces import EnvSpec, Task, TaskSampler


@dataclass
class TransitionDataset:
    """Transitions (s, a, r, s') with the task and the start of the history each belongs to.

    ``start[i]`` is the index of the first transition of i's episode (or trial): the window that
    goes with transition i is ``rows[max(start[i], i - H) : i]``, past transitions of the same task.
    """

    spec: EnvSpec
    obs: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray
    next_obs: np.ndarray
    dones: np.ndarray
    task: np.ndarray
    start: np.ndarray
    tasks: tuple[Task, ...] = ()

    @property
    def size(self) -> int:
        return len(self.obs)

    def rows(self) -> np.ndarray:
        return transition_rows(self.obs, self.actions, self.rewards, self.next_obs, self.spec)

    def batch(self, index: np.ndarray, length: int, rows: np.ndarray | None = None) -> dict[str, torch.Tensor]:
        """Tensors for the transitions at ``index``, each with its own trailing window of ``length``.

        ``group[i]`` says which row of ``window`` / ``mask`` goes with sample i (here: its own, i).
        """
        rows = self.rows() if rows is None else rows
        window, mask = gather_windows(rows, index, self.start[index], length)
        return self._tensors(index, window, mask, np.arange(len(index)))

    def context_batch(self, groups: Sequence[np.ndarray], anchors: np.ndarray, length: int,
                      rows: np.ndarray | None = None) -> dict[str, torch.Tensor]:
        """Tensors for the samples of ``groups``, group g sharing one window: the (at most ``length``)
        transitions of its episode before ``anchors[g]``."""
        rows = self.rows() if rows is None else rows
        window, mask = gather_windows(rows, anchors, self.start[anchors], length)
        index = np.concatenate(groups)
        group = np.repeat(np.arange(len(groups)), [len(g) for g in groups])
        return self._tensors(index, window, mask, group)

    def _tensors(self, index: np.ndarray, window: np.ndarray, mask: np.ndarray,
                 group: np.ndarray) -> dict[str, torch.Tensor]:
        return {
            "obs": torch.as_tensor(self.obs[index], dtype=torch.float32),
            "actions": torch.as_tensor(encode_actions(self.actions[index], self.spec)),
            "rewards": torch.as_tensor(self.rewards[index], dtype=torch.float32),
            "next_obs": torch.as_tensor(self.next_obs[index], dtype=torch.float32),
            "window": torch.as_tensor(window),
            "mask": torch.as_tensor(mask),
            "group": torch.as_tensor(group, dtype=torch.int64),
            "task": torch.as_tensor(self.task[index]),
        }

    def batches(self, batch_size: int, rng: np.random.Generator, *, length: int, mix_tasks: bool = True,
                context: str = "trailing", groups: int = 1) -> Iterator[dict[str, torch.Tensor]]:
        """One epoch of minibatches.

        ``context="trailing"``: each sample with its own trailing window; batches shuffled across tasks, or
        task after task when not ``mix_tasks``. ``context="task"`` (the paper's Algorithm 1): each batch
        holds ``groups`` groups of ``batch_size // groups`` samples of one task, and each group shares one
        window (see ``context_anchors``) that neither contains nor immediately precedes any of its samples.
        """
        rows = self.rows()
        if context == "trailing":
            if mix_tasks:
                order = rng.permutation(self.size)
                chunks = [order[i:i + batch_size] for i in range(0, self.size, batch_size)]
            else:
                chunks = self._task_chunks(batch_size, rng)
            for chunk in chunks:
                yield self.batch(chunk, length, rows)
            return
        if context != "task":
            raise ValueError(f"context must be 'trailing' or 'task', not {context!r}")
        chunks = self._task_chunks(max(1, batch_size // groups), rng)
        if mix_tasks:
            chunks = [chunks[i] for i in rng.permutation(len(chunks))]
        anchors = self.context_anchors(chunks, rng)
        lower = np.maximum(self.start[anchors], anchors - length)
        kept = [chunk[(chunk < lo) | (chunk > a)] for chunk, lo, a in zip(chunks, lower, anchors, strict=True)]
        for i in range(0, len(chunks), groups):
            members = [j for j in range(i, min(i + groups, len(chunks))) if len(kept[j])]
            if members:
                yield self.context_batch([kept[j] for j in members], anchors[members], length, rows)

    def context_anchors(self, chunks: Sequence[np.ndarray], rng: np.random.Generator) -> np.ndarray:
        """For each chunk (samples of one task), a random transition of the same task whose trailing window
        serves as the chunk's context. Transitions with at least one row of history are preferred, as a
        policy sees them from its second step on."""
        pools = {}
        for t in np.unique(self.task):
            same = np.flatnonzero(self.task == t)
            with_history = same[same > self.start[same]]
            pools[t] = with_history if len(with_history) else same
        return np.array([rng.choice(pools[self.task[chunk[0]]]) for chunk in chunks], dtype=np.int64)

    def _task_chunks(self, size: int, rng: np.random.Generator) -> list[np.ndarray]:
        """Each task's transitions, shuffled and cut into chunks of at most ``size``, task after task."""
        chunks = []
        for t in np.unique(self.task):
            idx = rng.permutation(np.flatnonzero(self.task == t))
            chunks += [idx[i:i + size] for i in range(0, len(idx), size)]
        return chunks

def collect_random(sampler: TaskSampler, tasks: Sequence[Task], steps: int, spec: EnvSpec, *, seed: int,
                   progress=None) -> TransitionDataset:
    """``steps`` transitions under a uniform random policy, split evenly over ``tasks``."""
    env = gym.wrappers.TimeLimit(sampler.make_env(spec.action_kind), max_episode_steps=sampler.horizon)
    env.action_space.seed(seed)
    per_task = np.full(len(tasks), steps // len(tasks))
    per_task[: steps % len(tasks)] += 1
    cols: dict[str, list] = {k: [] for k in ("obs", "actions", "rewards", "next_obs", "dones", "task", "start")}
    if progress is not None:
        progress.start("offline data", total=steps, unit="steps")
    n = 0
    for t, (task, count) in enumerate(zip(tasks, per_task, strict=True)):
        env.unwrapped.set_task(task)
        obs, _ = env.reset(seed=seed + t)
        episode_start = n
        for _ in range(int(count)):
            action = env.action_space.sample()
            next_obs, reward, terminated, truncated, _ = env.step(action)
            for key, value in (("obs", obs), ("actions", action), ("rewards", reward),
                               ("next_obs", next_obs), ("dones", terminated), ("task", t),
                               ("start", episode_start)):
                cols[key].append(value)
            n += 1
            obs = next_obs
            if terminated or truncated:
                obs, _ = env.reset()
                episode_start = n
            if progress is not None and n % 1000 == 0:
                progress.update("offline data", n)
    env.close()
    if progress is not None:
        progress.finish("offline data")
    return TransitionDataset(
        spec=spec,
        obs=np.asarray(cols["obs"], dtype=np.float32),
        actions=np.asarray(cols["actions"]),
        rewards=np.asarray(cols["rewards"], dtype=np.float32),
        next_obs=np.asarray(cols["next_obs"], dtype=np.float32),
        dones=np.asarray(cols["dones"], dtype=bool),
        task=np.asarray(cols["task"], dtype=np.int64),
        start=np.asarray(cols["start"], dtype=np.int64),
        tasks=tuple(tasks),
    )
