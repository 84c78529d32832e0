"""VariBAD as a metazoo method: the policy sees [s | belief mean | belief logvar], the VAE trains online.

Pieces:

- ``BeliefHistory`` / ``BeliefObservation``: the online pipeline. Each env's GRU hidden state advances by
  one step per transition (no window is recomputed) and resets only at a trial boundary, so the belief
  survives an episode boundary inside a trial but not a task change.
- ``TrialStore``: the VAE's own buffer of complete trials, filled by the training env.
- ``VAECallback``: VAE updates every ``update_every`` env steps during policy learning; after each, the open
  trials of the training env are re-encoded with the new weights (the original's
  ``encode_running_trajectory``), so no carried belief mixes encoder versions.
- ``BeliefReplayBuffer`` (SAC): stores each transition once with its position in its trial and the beliefs
  seen when acting; after each VAE update the whole buffer is re-encoded once with the *current* encoder over
  every stored trial prefix, so a sampled batch is an index lookup.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.type_aliases import ReplayBufferSamples
from stable_baselines3.common.vec_env import VecEnv, VecNormalize

from metazoo.envs import HistoryVecEnv
from metazoo.errors import ConfigError, TrainingDivergedError
from metazoo.history import HistoryBuffer
from metazoo.interfaces import AgentInfo, EnvSpec, Method
from metazoo.sequences import WindowLayout, WindowReplayBuffer
from metazoo_varibad.config import VariBADConfig
from metazoo_varibad.networks import BeliefEncoder, VariBADVAE
from metazoo_varibad.normalise import BeliefNormalizer, BeliefStatsCallback


class TrialStore:
    """The VAE's trajectory buffer: the newest ``capacity`` complete trials, each a (T, D) array of rows."""

    def __init__(self, capacity: int) -> None:
        self.trials: deque[np.ndarray] = deque(maxlen=capacity)

    def __len__(self) -> int:
        return len(self.trials)

    def add(self, trial: np.ndarray) -> None:
        self.trials.append(trial)

    def sample(self, n: int, rng: np.random.Generator) -> tuple[torch.Tensor, torch.Tensor]:
        """``n`` trials drawn uniformly (with replacement), zero-padded to the longest: (rows, lengths)."""
        chosen = [self.trials[i] for i in rng.integers(len(self.trials), size=n)]
        lengths = np.array([len(t) for t in chosen])
        rows = np.zeros((n, lengths.max(), chosen[0].shape[1]), dtype=np.float32)
        for i, t in enumerate(chosen):
            rows[i, : len(t)] = t
        return torch.as_tensor(rows), torch.as_tensor(lengths)


class BeliefHistory(HistoryBuffer):
    """A one-row history that also advances each env's GRU hidden state and keeps each env's open trial.

    ``reset(envs)`` with a mask (a trial ended) forgets those envs and hands their finished trials to the
    store, if any; ``reset()`` with no argument (the vector env was reset) forgets every env and drops its
    partial trial. ``last_prefix[i]`` is the number of earlier transitions in the trial of env i's newest one.
    ``reencode()`` recomputes every hidden state from its open trial with the encoder's current weights.
    """

    def __init__(self, num_envs: int, spec: EnvSpec, encoder: BeliefEncoder, store: TrialStore | None) -> None:
        super().__init__(num_envs, 1, spec)
        self.encoder = encoder
        self.store = store
        self.hidden = torch.zeros(num_envs, encoder.hidden_size)
        self.steps = np.zeros(num_envs, dtype=np.int64)
        self.last_prefix = np.zeros(num_envs, dtype=np.int64)
        self.open: list[list[np.ndarray]] = [[] for _ in range(num_envs)]

    def reset(self, envs: np.ndarray | None = None) -> None:
        super().reset(envs)
        idx = np.arange(self.num_envs) if envs is None else np.arange(self.num_envs)[envs]
        for i in idx:
            if envs is not None and self.store is not None and self.open[i]:
                self.store.add(np.stack(self.open[i]))
            self.open[i] = []
        self.hidden[torch.as_tensor(idx, dtype=torch.long)] = 0.0
        self.steps[idx] = 0

    def push(self, obs: np.ndarray, actions: np.ndarray, rewards: np.ndarray, next_obs: np.ndarray) -> None:
        super().push(obs, actions, rewards, next_obs)
        rows = self.rows[:, 0].copy()
        with torch.no_grad():
            self.hidden = self.encoder.rnn.step(torch.as_tensor(rows), self.hidden)
        self.last_prefix = self.steps.copy()
        self.steps += 1
        for i in range(self.num_envs):
            self.open[i].append(rows[i])

    @torch.no_grad()
    def reencode(self) -> None:
        """Every env's hidden state from one GRU pass over its open trial (the original's
        ``encode_running_trajectory``), so that no belief mixes weights from before and after an update."""
        lengths = [len(trial) for trial in self.open]
        if not max(lengths):
            return
        rows = np.zeros((self.num_envs, max(lengths), self.spec.transition_dim), dtype=np.float32)
        for i, trial in enumerate(self.open):
            if trial:
                rows[i, : len(trial)] = np.stack(trial)
        hidden = self.encoder.rnn(torch.as_tensor(rows))
        self.hidden = hidden[torch.arange(self.num_envs), torch.as_tensor(lengths)]

    def beliefs(self) -> np.ndarray:
        with torch.no_grad():
            return torch.cat(self.encoder.belief(self.hidden), dim=-1).numpy()


class BeliefObservation(HistoryVecEnv):
    """Observations become [s | mean | logvar] of each env's own belief; ``info["trial_step"]`` is the
    number of earlier transitions in the trial of the step just taken (what ``BeliefReplayBuffer`` needs)."""

    def __init__(self, venv: VecEnv, spec: EnvSpec, encoder: BeliefEncoder, store: TrialStore | None) -> None:
        space = gym.spaces.Box(-np.inf, np.inf, shape=(spec.obs_dim + 2 * encoder.latent_dim,), dtype=np.float32)
        super().__init__(venv, spec, length=1, reset_on="trial", observation_space=space)
        self.history = BeliefHistory(venv.num_envs, spec, encoder, store)

    #: A trial length here makes the observation carry the clock, steps / clock, in every belief coordinate
    #: instead of the belief (VI-HN's ``blind_input=clock`` probe); the VAE trains as usual.
    clock: int | None = None

    def observe(self, obs: np.ndarray) -> np.ndarray:
        states = np.asarray(obs, dtype=np.float32).reshape(len(obs), -1)
        beliefs = self.history.beliefs()
        if self.clock:
            beliefs = np.repeat((self.history.steps / self.clock)[:, None], beliefs.shape[1], axis=1)
        return np.concatenate([states, beliefs], axis=1).astype(np.float32)

    def step_wait(self):
        obs, rewards, dones, infos = super().step_wait()
        for i, info in enumerate(infos):
            info["trial_step"] = int(self.history.last_prefix[i])
        return obs, rewards, dones, infos

    def current_observations(self) -> np.ndarray:
        """The observations of the latest step, with the beliefs the history holds now."""
        return self.observe(self._last_obs)


class BeliefReplayBuffer(WindowReplayBuffer):
    """SAC's replay buffer for VariBAD: s, a, r, s', the transition's position in its trial and its two beliefs.

    ``add`` keeps the beliefs the policy saw when acting: the one before the transition (with s) and the one
    after it (with s'), so sampling a batch is an index lookup. The encoder only changes at VAE updates
    (``encoder.version``); the first batch sampled after one re-encodes the whole buffer with the *current*
    encoder (``self.encoder``, set by ``VAECallback`` at the start of learning and never pickled): one GRU
    unroll over every stored trial at once, in chunks of at most ``reencode_rows`` padded rows. A trial whose
    first transitions the ring has overwritten is re-encoded from its oldest stored one. Memory per
    transition: the stored transition, two counters and two beliefs (2 x 2 x latent_dim), whatever the trial
    length ``layout.length``.
    """

    encoder: BeliefEncoder | None = None

    def __init__(self, *args: Any, layout: WindowLayout, latent_dim: int, reencode_rows: int = 1 << 15,
                 **kwargs: Any) -> None:
        super().__init__(*args, layout=layout, **kwargs)
        self.reencode_rows = reencode_rows
        self.belief = np.zeros((self.buffer_size, self.n_envs, 2 * latent_dim), dtype=np.float32)
        self.next_belief = np.zeros_like(self.belief)
        self.belief_version = -1  # the encoder version of the stored beliefs; -1: not known

    def add(self, obs: np.ndarray, next_obs: np.ndarray, action: np.ndarray, reward: np.ndarray, done: np.ndarray,
            infos: list[dict[str, Any]]) -> None:
        if self.pos == 0 and not self.full:  # an empty buffer takes the acting encoder's version
            self.belief_version = -1 if self.encoder is None else int(self.encoder.version)
        prefix = np.array([int(info.get("trial_step", 0)) for info in infos], dtype=np.int32)
        self.window_count[self.pos] = np.minimum(prefix, self.layout.length - 1)
        o = self.layout.obs_dim
        obs, next_obs = np.asarray(obs).reshape(self.n_envs, -1), np.asarray(next_obs).reshape(self.n_envs, -1)
        self.belief[self.pos], self.next_belief[self.pos] = obs[:, o:], next_obs[:, o:]
        ReplayBuffer.add(self, obs[:, :o], next_obs[:, :o], action, reward, done, infos)

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        state.pop("encoder", None)
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        """A buffer pickled before beliefs were stored per transition gets them at its first sampled batch."""
        if "belief" not in state:
            cache = state.pop("belief_cache")
            state.pop("cache_version", None)
            state.update(belief=np.zeros_like(cache), next_belief=np.zeros_like(cache), belief_version=-1,
                         reencode_rows=1 << 15)
        self.__dict__.update(state)

    def trials(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(last position, env, length) of every stored trial prefix, oldest stored transition first per env."""
        n = self.buffer_size if self.full else self.pos
        order = (self.pos + np.arange(n)) % self.buffer_size if self.full else np.arange(n)
        starts = self.window_count[order] == 0  # (n, n_envs)
        starts[:1] = True  # a trial the ring has cut begins at the oldest stored transition
        first, env = np.nonzero(starts)
        by_env = np.lexsort((first, env))
        first, env = first[by_env], env[by_env]
        end = np.append(first[1:], n)
        end[np.append(env[1:] != env[:-1], True)] = n
        return order[end - 1], env, end - first

    @torch.no_grad()
    def reencode(self) -> None:
        """Every stored belief from the current encoder over its trial prefix, one chunked GRU unroll."""
        version = int(self.encoder.version)
        if self.full or self.pos:
            self._reencode_stored()
        self.belief_version = version

    def _reencode_stored(self) -> None:
        last, env, length = self.trials()
        by_length = np.argsort(-length, kind="stable")
        per_chunk = max(1, self.reencode_rows // self.layout.length)
        for part in np.array_split(by_length, range(per_chunk, len(by_length), per_chunk)):
            span = int(length[part].max())
            rows, mask = self._windows(last[part], env[part], length[part])
            beliefs = self.encoder.flat_beliefs(torch.as_tensor(rows[:, :span])).numpy()
            pos = (last[part, None] - length[part, None] + 1 + np.arange(span)) % self.buffer_size
            valid = mask[:, :span].astype(bool)
            where = pos[valid], np.broadcast_to(env[part, None], pos.shape)[valid]
            self.belief[where] = beliefs[:, :-1][valid]
            self.next_belief[where] = beliefs[:, 1:][valid]

    def beliefs(self, pos: np.ndarray, env: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Current-encoder beliefs before and after the transitions at (pos, env)."""
        if self.encoder is None:
            raise RuntimeError("BeliefReplayBuffer has no encoder; VariBAD's VAECallback sets it at learn()")
        if self.belief_version != self.encoder.version:
            self.reencode()
        return self.belief[pos, env], self.next_belief[pos, env]

    def _get_samples(self, batch_inds: np.ndarray, env: VecNormalize | None = None) -> ReplayBufferSamples:
        env_indices = np.random.randint(0, high=self.n_envs, size=(len(batch_inds),))
        belief, next_belief = self.beliefs(batch_inds, env_indices)
        obs = np.concatenate([self.observations[batch_inds, env_indices], belief], axis=1)
        next_obs = np.concatenate([self.next_observations[batch_inds, env_indices], next_belief], axis=1)
        dones = self.dones[batch_inds, env_indices] * (1 - self.timeouts[batch_inds, env_indices])
        data = (obs, self.actions[batch_inds, env_indices], next_obs, dones.reshape(-1, 1),
                self.rewards[batch_inds, env_indices].reshape(-1, 1))
        return ReplayBufferSamples(*tuple(map(self.to_torch, data)))


class VAECallback(BaseCallback):
    """Runs the method's VAE updates every ``update_every`` env steps and links the SAC buffer's encoder.

    After an update, the observation SB3 acts on next (``new_obs``) gets the beliefs re-encoded with the new
    weights, so the next action already uses them."""

    def __init__(self, method: VariBAD) -> None:
        super().__init__()
        self.method = method
        self._last = 0

    def _on_training_start(self) -> None:
        buffer = getattr(self.model, "replay_buffer", None)
        if isinstance(buffer, BeliefReplayBuffer):
            buffer.encoder = self.method.vae.encoder
        self._last = self.num_timesteps

    def _on_step(self) -> bool:
        if self.num_timesteps - self._last >= self.method.config.update_every:
            self._last = self.num_timesteps
            losses = self.method.train_vae()
            for k, v in losses.items():
                self.logger.record(f"vae/{k}", v)
            acting = self.method.acting
            if losses and acting is not None:
                # SB3 acts next on ``new_obs`` (it becomes ``_last_obs``): give it the re-encoded beliefs
                self.locals["new_obs"][...] = acting.current_observations()
        return True


class VariBAD(Method):
    """VariBAD (Zintgraf et al., 2020): a policy on the state and the VAE's belief, detached from the RL loss."""

    name = "varibad"
    config_model = VariBADConfig
    config: VariBADConfig

    def __init__(self, config: VariBADConfig, *, spec: EnvSpec, seed: int = 0) -> None:
        super().__init__(config, spec=spec, seed=seed)
        torch.manual_seed(seed)
        self.vae = VariBADVAE(spec, config)
        if not (config.decode_reward or config.decode_state):
            raise ConfigError("VariBAD needs a decoder: set method.decode_reward or method.decode_state to true")
        self.optimizer = torch.optim.Adam(self.vae.parameters(), lr=config.learning_rate)
        self.store = TrialStore(config.buffer_trials)
        self.rng = np.random.default_rng(seed)
        self.updates = 0
        self.acting: BeliefObservation | None = None  # the training env, re-encoded after every VAE update

    def wrap_env(self, venv: VecEnv, *, training: bool) -> VecEnv:
        wrapped = BeliefObservation(venv, self.spec, self.vae.encoder, self.store if training else None)
        if training:
            self.acting = wrapped
        return wrapped

    def agent_kwargs(self, agent: AgentInfo) -> dict[str, dict[str, Any]]:
        kwargs: dict[str, dict[str, Any]] = {}
        if self.standardises_belief:
            kwargs["policy_kwargs"] = {"features_extractor_class": BeliefNormalizer,
                                       "features_extractor_kwargs": {"state_dim": self.spec.obs_dim}}
        if agent.on_policy:  # PPO keeps the beliefs seen when acting: detached, as in the original
            return kwargs
        layout = WindowLayout.of(self.spec, self.trial_length)
        kwargs["algo_kwargs"] = {"replay_buffer_class": BeliefReplayBuffer,
                                 "replay_buffer_kwargs": {"layout": layout, "latent_dim": self.config.latent_dim}}
        return kwargs

    @property
    def standardises_belief(self) -> bool:
        """Whether the policy reads the belief standardised by running statistics (``policy_input``)."""
        return self.config.policy_input == "standardised"

    def callbacks(self) -> list[BaseCallback]:
        stats = [BeliefStatsCallback(self.spec.obs_dim)] if self.standardises_belief else []
        return [VAECallback(self), *stats]

    def train_vae(self) -> dict[str, float]:
        """``config.updates`` ELBO gradient steps on trials of the store, then the training env's open trials
        are re-encoded with the new weights; the mean losses (empty, and nothing done, if no trial yet)."""
        if not len(self.store):
            return {}
        sums: dict[str, float] = {}
        for _ in range(self.config.updates):
            rows, lengths = self.store.sample(self.config.batch_trials, self.rng)
            losses = self.vae.losses(rows, lengths)
            if not torch.isfinite(losses["total"]):
                raise TrainingDivergedError(f"VariBAD's VAE loss became {losses['total'].item()} after "
                                            f"{self.updates} updates; lower method.learning_rate")
            self.optimizer.zero_grad()
            losses["total"].backward()
            self.optimizer.step()
            self.updates += 1
            self.vae.encoder.version = self.updates  # invalidates beliefs cached by BeliefReplayBuffer
            for k, v in losses.items():
                sums[k] = sums.get(k, 0.0) + float(v.detach()) / self.config.updates
        if self.acting is not None:
            self.acting.history.reencode()
        return sums

    def summary(self) -> dict[str, Any]:
        """The number of VAE gradient steps taken so far."""
        return {"vae_updates": self.updates}

    def state_dict(self) -> dict[str, Any]:
        """The VAE, its optimiser and counters. The trial store is data, not learned state: a resumed run
        refills it from the trials it plays (as SB3 refills a replay buffer that was not saved)."""
        return {"vae": self.vae.state_dict(), "optimizer": self.optimizer.state_dict(),
                "updates": self.updates, "rng": self.rng.bit_generator.state}

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        self.vae.load_state_dict(state["vae"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.updates = int(state["updates"])
        self.vae.encoder.version = self.updates
        self.rng.bit_generator.state = state["rng"]
