"""A carried recurrent state and sequence replay, for methods whose networks own a GRU (RMF-RL, RNN-HN).

The design of recurrent off-policy RL (R2D2, Kapturowski et al. 2019; pomdp-baselines, Ni et al. 2022):

- **Acting is one GRU cell step.** ``CarryObservation`` extends the windowed observation of
  ``metazoo.sequences`` with slots for each network's hidden state *before* the current step::

      [ s (obs_dim) | window (H x row_dim) | mask (H) | hidden (slots x hidden_size) ]

  A network reads its input x_t (built from s_t and the last window row, the transition just before
  s_t) and its slot h_{t-1}, and computes h_t = GRU(x_t, h_{t-1}); at a trial's first step (empty
  window) h_{t-1} is zero. While training, the wrapper is attached (``CarryLink``) to the policy's
  ``carry`` and writes each network's h_t into the next observation, so the carried state covers the
  whole trial. An unattached wrapper (evaluation) writes zeros; the policy then carries the state
  through SB3's ``predict(obs, state)``, which the evaluation protocol passes back every step. The
  window needs one row, the transition before s_t: methods pass ``length=1``.
- **Learning unrolls each GRU once per update over sampled chunks.** ``SequenceReplayBuffer`` stores
  every transition once, with the hidden states written while acting, and samples chunks of
  ``chunk_length`` contiguous steps of one trial, preceded by up to ``burn_in`` steps (fewer at a
  trial's start) that warm the stored state up with the current weights and carry no loss. A chunk
  never crosses a trial boundary or the newest stored transition: the steps after one are padding,
  outside the loss mask. The batch it returns holds sequences ``(B, T, SequenceLayout.width)`` as
  observations and, as actions, rewards and dones, the rows of the loss steps only, so that SB3's
  SAC update averages its losses over the valid steps. ``RecurrentFeatures`` turns such a sequence
  into the features of those steps (one GRU unroll) and, for next observations, one more batched GRU
  cell step on (a_t, r_t, s'_t). PPO's ``SequenceRolloutBuffer`` does the same for pieces of a rollout.
"""

from __future__ import annotations

import math
from abc import abstractmethod
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, NamedTuple

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3.common.buffers import ReplayBuffer, RolloutBuffer
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from stable_baselines3.common.type_aliases import ReplayBufferSamples, RolloutBufferSamples
from stable_baselines3.common.vec_env import VecEnv, VecNormalize
from torch import nn

from metazoo.gru import HAND_BACKWARD_STEPS, unroll
from metazoo.history import transition_rows
from metazoo.interfaces import EnvSpec
from metazoo.sequences import WindowLayout, WindowObservation, WindowSACPolicy, parameter_versions

#: Slot of the actor's hidden state; critics (and SAC's critic target) use ``CRITIC_SLOT``.
ACTOR_SLOT, CRITIC_SLOT = 0, 1


@dataclass(frozen=True)
class CarryLayout:
    """A windowed observation (``WindowLayout``) followed by ``slots`` hidden states of ``hidden`` floats."""

    window: WindowLayout
    slots: int
    hidden: int

    @classmethod
    def of(cls, spec: EnvSpec, length: int, slots: int, hidden: int) -> CarryLayout:
        return cls(WindowLayout.of(spec, length), slots, hidden)

    @property
    def size(self) -> int:
        return self.window.size + self.slots * self.hidden

    def space(self) -> gym.spaces.Box:
        return gym.spaces.Box(-np.inf, np.inf, shape=(self.size,), dtype=np.float32)

    def window_part(self, flat: torch.Tensor) -> torch.Tensor:
        """The ``[s | window | mask]`` part, for networks that read the window."""
        return flat[:, : self.window.size]

    def hidden_part(self, flat: torch.Tensor | np.ndarray) -> torch.Tensor | np.ndarray:
        """(B, slots, hidden) carried states."""
        return flat[:, self.window.size:].reshape(len(flat), self.slots, self.hidden)

    def step(self, flat: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """(s_t, the transition row just before it (zeros at a trial's start), first) of a batch of observations."""
        state, window, mask = self.window.split(self.window_part(flat))
        count = mask.sum(dim=1).round().long()
        last = window[torch.arange(len(flat), device=flat.device), (count - 1).clamp(min=0)]
        first = count == 0
        return state, last * (~first).unsqueeze(1), first

    def with_hidden(self, flat: np.ndarray, hidden: np.ndarray) -> np.ndarray:
        """A copy of observations ``flat`` whose slots hold ``hidden`` (B, slots * hidden)."""
        out = np.array(flat, dtype=np.float32, copy=True).reshape(len(flat), -1)
        out[:, self.window.size:] = np.asarray(hidden, dtype=np.float32).reshape(len(out), -1)
        return out


Carrier = Callable[[np.ndarray], np.ndarray]


class CarryObservation(WindowObservation):
    """Observations ``[s | window | mask | hidden]`` (``CarryLayout``); the hidden slots come from a carrier.

    ``attach(carrier)`` gives a function from the current observations (B, size) to the hidden states
    after their step (B, slots * hidden); the wrapper calls it once per vector step and writes the
    result into the next observations (zeros where a new trial starts). Unattached, the slots are zeros.
    """

    def __init__(self, venv: VecEnv, spec: EnvSpec, *, length: int, slots: int, hidden: int,
                 reset_on: str = "trial") -> None:
        super().__init__(venv, spec, length=length, reset_on=reset_on)
        self.carry_layout = CarryLayout.of(spec, length, slots, hidden)
        self.observation_space = self.carry_layout.space()
        self.carrier: Carrier | None = None
        self._hidden = np.zeros((venv.num_envs, slots * hidden), dtype=np.float32)
        self._current: np.ndarray | None = None

    def attach(self, carrier: Carrier | None) -> None:
        self.carrier = carrier

    def observe(self, obs: np.ndarray) -> np.ndarray:
        windowed = super().observe(obs)
        fresh = self.history.count == 0
        hidden = np.where(fresh[:, None], 0.0, self._hidden).astype(np.float32)
        return np.concatenate([windowed, hidden], axis=1)

    def reset(self) -> np.ndarray:
        self._hidden[:] = 0.0
        self._current = super().reset()
        return self._current

    def step_wait(self):
        if self.carrier is not None and self._current is not None:
            self._hidden = np.asarray(self.carrier(self._current), dtype=np.float32).reshape(self._hidden.shape)
        obs, rewards, dones, infos = super().step_wait()
        self._current = obs
        return obs, rewards, dones, infos


def find_carry_env(venv: Any) -> CarryObservation | None:
    """The ``CarryObservation`` in a chain of vector-env wrappers, if any."""
    while venv is not None:
        if isinstance(venv, CarryObservation):
            return venv
        venv = getattr(venv, "venv", None)
    return None


class CarryLink(BaseCallback):
    """Attaches the training env's ``CarryObservation`` to the policy's ``carry`` at the start of every ``learn``.

    Policies without ``carry`` (an on-policy agent on the window path) detach it, so its slots stay zero.
    """

    def _on_training_start(self) -> None:
        env = find_carry_env(self.training_env)
        if env is not None:
            env.attach(getattr(self.model.policy, "carry", None))

    def _on_step(self) -> bool:
        return True


@dataclass(frozen=True)
class SequenceLayout:
    """The columns of one step of a sampled sequence: ``[s | prev row | row | hidden | valid | loss | next]``.

    ``prev row`` is the transition before the step (zeros at a trial's start), ``row`` the step's own
    transition (s, a, r, s'); ``hidden`` the stored states before the step; ``valid`` marks steps of the
    chunk's trial, ``loss`` the steps the losses are computed at, ``next`` (constant over a batch) that the
    features asked for are those of the next observations s'.
    """

    obs_dim: int
    row_dim: int
    slots: int
    hidden: int

    @classmethod
    def of(cls, carry: CarryLayout) -> SequenceLayout:
        return cls(carry.window.obs_dim, carry.window.row_dim, carry.slots, carry.hidden)

    @property
    def width(self) -> int:
        return self.obs_dim + 2 * self.row_dim + self.slots * self.hidden + 3

    def join(self, state: np.ndarray, prev: np.ndarray, row: np.ndarray, hidden: np.ndarray, valid: np.ndarray,
             loss: np.ndarray, next_step: bool) -> np.ndarray:
        flags = np.stack([valid, loss, np.full(valid.shape, float(next_step))], axis=-1)
        return np.concatenate([state, prev, row, hidden, flags], axis=-1).astype(np.float32)

    def split(self, seq: torch.Tensor) -> SequenceParts:
        o, r, h = self.obs_dim, self.row_dim, self.slots * self.hidden
        hidden = seq[:, 0, o + 2 * r:o + 2 * r + h].reshape(len(seq), self.slots, self.hidden)
        return SequenceParts(seq[..., :o], seq[..., o:o + r], seq[..., o + r:o + 2 * r], hidden,
                             seq[..., -3] > 0.5, seq[..., -2] > 0.5, bool(seq[0, 0, -1] > 0.5))


class SequenceParts(NamedTuple):
    """A batch of sequences taken apart (``SequenceLayout.split``); ``hidden`` is the stored state at step 0."""

    state: torch.Tensor
    prev: torch.Tensor
    row: torch.Tensor
    hidden: torch.Tensor
    valid: torch.Tensor
    loss: torch.Tensor
    next_step: bool


class SequenceReplayBuffer(ReplayBuffer):
    """An SB3 replay buffer that samples chunks of trials for ``RecurrentFeatures`` (see the module docstring).

    Stores s, a, r, s', the transition before each step and the hidden states the observation carried
    (``CarryLayout``), once per transition. ``sample(batch_size)`` draws ``ceil(batch_size / chunk_length)``
    chunks, each starting at a stored transition drawn uniformly, so that an update sees about
    ``batch_size`` loss steps, as plain SAC does.
    """

    def __init__(self, buffer_size: int, observation_space: gym.spaces.Space, action_space: gym.spaces.Space,
                 device: torch.device | str = "auto", n_envs: int = 1, optimize_memory_usage: bool = False,
                 handle_timeout_termination: bool = True, *, layout: CarryLayout, chunk_length: int,
                 burn_in: int = 0) -> None:
        if optimize_memory_usage:
            raise ValueError("SequenceReplayBuffer stores next observations itself; use optimize_memory_usage=False")
        if chunk_length < 1 or burn_in < 0:
            raise ValueError("a chunk has at least one step and a burn-in of zero or more")
        self.layout, self.chunk_length, self.burn_in = layout, chunk_length, burn_in
        self.sequence = SequenceLayout.of(layout)
        o = layout.window.obs_dim
        state_space = gym.spaces.Box(-np.inf, np.inf, shape=(o,), dtype=np.float32)
        super().__init__(buffer_size, state_space, action_space, device, n_envs, False, handle_timeout_termination)
        self.prev_rows = np.zeros((self.buffer_size, self.n_envs, layout.window.row_dim), dtype=np.float32)
        self.first = np.zeros((self.buffer_size, self.n_envs), dtype=bool)
        self.hidden = np.zeros((self.buffer_size, self.n_envs, layout.slots * layout.hidden), dtype=np.float32)
        self._discrete = not isinstance(action_space, gym.spaces.Box)
        self._spec = EnvSpec(o, self.action_dim if not self._discrete else int(action_space.n),
                             "discrete" if self._discrete else "continuous", 0)

    def add(self, obs: np.ndarray, next_obs: np.ndarray, action: np.ndarray, reward: np.ndarray, done: np.ndarray,
            infos: list[dict[str, Any]]) -> None:
        flat = torch.as_tensor(np.asarray(obs, dtype=np.float32).reshape(self.n_envs, -1))
        state, prev, first = self.layout.step(flat)
        self.prev_rows[self.pos] = prev.numpy()
        self.first[self.pos] = first.numpy()
        self.hidden[self.pos] = self.layout.hidden_part(flat).reshape(self.n_envs, -1).numpy()
        next_states = np.asarray(next_obs, dtype=np.float32).reshape(self.n_envs, -1)[:, : self.layout.window.obs_dim]
        super().add(state.numpy(), next_states, action, reward, done, infos)

    def _env_actions(self, actions: np.ndarray) -> np.ndarray:
        """Stored actions are SB3's scaled ones in [-1, 1]; transition rows hold the env's own actions."""
        if self._discrete:
            return actions.reshape(-1)
        low, high = self.action_space.low, self.action_space.high
        return low + 0.5 * (actions + 1.0) * (high - low)

    def _stored_before(self, pos: np.ndarray) -> np.ndarray:
        """How many transitions older than ``pos`` are still stored (the ring's oldest sits at ``self.pos``)."""
        return (pos - self.pos) % self.buffer_size if self.full else pos

    def _burn_in_steps(self, start: np.ndarray, env: np.ndarray) -> np.ndarray:
        """Steps of the same trial, at most ``burn_in``, stored before each chunk start."""
        back = np.arange(self.burn_in + 1)
        pos = (start[:, None] - back[None, :]) % self.buffer_size
        first = self.first[pos, env[:, None]] | (back[None, :] >= self._stored_before(start)[:, None])
        first[:, -1] = True
        return np.argmax(first, axis=1)

    def chunks(self, start: np.ndarray, env: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Positions (B, T) of the sequences for chunk starts ``start`` of envs ``env``, their valid and loss masks.

        T = burn_in + chunk_length. A sequence begins up to ``burn_in`` steps before its start (never before
        its trial's first step or the oldest stored transition) and is valid up to its trial's last stored step.
        """
        length = self.burn_in + self.chunk_length
        back = self._burn_in_steps(start, env)
        first_pos = start - back
        steps = np.arange(length)[None, :]
        pos = (first_pos[:, None] + steps) % self.buffer_size
        newest = (self.pos - 1 - first_pos) % self.buffer_size if self.full else self.pos - 1 - first_pos
        new_trial = self.first[pos, env[:, None]] & (steps > 0)
        valid = (np.cumsum(new_trial, axis=1) == 0) & (steps <= newest[:, None])
        loss = valid & (steps >= back[:, None]) & (steps < back[:, None] + self.chunk_length)
        return pos, valid, loss

    def sample(self, batch_size: int, env: VecNormalize | None = None) -> ReplayBufferSamples:
        upper = self.buffer_size if self.full else self.pos
        n_chunks = max(1, math.ceil(batch_size / self.chunk_length))
        start = np.random.randint(0, upper, size=n_chunks)
        envs = np.random.randint(0, high=self.n_envs, size=n_chunks)
        return self.samples(start, envs)

    def samples(self, start: np.ndarray, envs: np.ndarray) -> ReplayBufferSamples:
        """The batch of the chunks at ``start`` of ``envs``: sequences, and the loss steps' actions, rewards, dones."""
        pos, valid, loss = self.chunks(start, envs)
        env = np.broadcast_to(envs[:, None], pos.shape)
        state = self.observations[pos, env]
        rows = transition_rows(state.reshape(-1, state.shape[-1]),
                               self._env_actions(self.actions[pos, env].reshape(pos.size, -1)),
                               self.rewards[pos, env].reshape(-1),
                               self.next_observations[pos, env].reshape(-1, state.shape[-1]),
                               self._spec).reshape(*pos.shape, -1)
        keep = valid[..., None]
        parts = (state * keep, self.prev_rows[pos, env] * keep, rows * keep, self.hidden[pos, env] * keep,
                 valid.astype(np.float32), loss.astype(np.float32))
        obs, next_obs = self.sequence.join(*parts, next_step=False), self.sequence.join(*parts, next_step=True)
        dones = self.dones[pos, env] * (1 - self.timeouts[pos, env])
        data = (obs, self.actions[pos, env][loss], next_obs, dones[loss].reshape(-1, 1),
                self.rewards[pos, env][loss].reshape(-1, 1))
        return ReplayBufferSamples(*tuple(map(self.to_torch, data)))


class RecurrentFeatures(BaseFeaturesExtractor):
    """A features extractor around a one-layer GRU that reads a carried state or a sequence batch.

    Subclasses define the GRU input of a step, ``inputs(s_t, prev row)``, and the features,
    ``readout(h_t, s_t)``. Two ways in, one function: h_t = GRU(x_t, h_{t-1}) from h = 0 at the
    trial's start.

    - a 2-D ``CarryLayout`` observation (acting): one cell step from the slot ``self.slot``;
    - a 3-D ``SequenceLayout`` batch (``SequenceReplayBuffer``, ``SequenceRolloutBuffer``): one unroll from
      the stored state at step 0, the features of the loss steps (of s', with one more cell step, when the
      batch asks for next steps).
    """

    gru: nn.GRU

    def __init__(self, observation_space: gym.spaces.Box, *, layout: CarryLayout, features_dim: int) -> None:
        super().__init__(observation_space, features_dim=features_dim)
        self.layout = layout
        self.sequence = SequenceLayout.of(layout)
        self.slot = ACTOR_SLOT
        # The last current-step unroll: (parameter versions, its sequence, the GRU outputs), see ``_unroll``.
        self._kept: tuple[tuple[int, ...], torch.Tensor, torch.Tensor] | None = None
        # The last acting step without gradients: (parameter versions, its observations, h_t), see ``step``.
        self._kept_step: tuple[tuple[int, ...], torch.Tensor, torch.Tensor] | None = None

    @abstractmethod
    def inputs(self, state: torch.Tensor, prev: torch.Tensor) -> torch.Tensor:
        """The GRU input of a step from its observation s_t and the transition row before it (..., row_dim)."""

    @abstractmethod
    def readout(self, hidden: torch.Tensor, state: torch.Tensor) -> torch.Tensor:
        """Features (N, features_dim) from the hidden state after a step and the step's observation."""

    def forget(self, *_: Any) -> None:
        """Drop the kept unroll (the weights changed); any arguments are ignored, so that it serves as an
        optimiser's step hook."""
        self._kept = None
        self._kept_step = None

    def cell(self, x: torch.Tensor, hidden: torch.Tensor) -> torch.Tensor:
        """One GRU step with the weights of ``self.gru`` (the same numbers as the unrolled GRU)."""
        g = self.gru
        return torch.gru_cell(x, hidden, g.weight_ih_l0, g.weight_hh_l0, g.bias_ih_l0, g.bias_hh_l0)

    def step(self, flat: torch.Tensor) -> torch.Tensor:
        """h_t from a batch of ``CarryLayout`` observations: the slot's h_{t-1} (zero at a trial's start), x_t.

        Acting asks twice for each step: the policy's forward pass for the action (PPO: for the value too),
        then ``carry`` for the state to write into the next observations. Without gradients, the second
        request returns the first one's h_t, exactly, when the observations are equal and the weights have
        not changed (their version counters, and ``forget`` after every optimiser step, which the carrying
        policies hook because fused Adam leaves the counters alone).
        """
        if torch.is_grad_enabled():
            self._kept_step = None
            return self._step(flat)
        versions, kept = parameter_versions(self), self._kept_step
        if kept is not None and kept[0] == versions and torch.equal(kept[1], flat):  # False for other shapes
            return kept[2]
        h = self._step(flat)
        self._kept_step = (versions, flat.clone(), h)
        return h

    def _step(self, flat: torch.Tensor) -> torch.Tensor:
        state, prev, first = self.layout.step(flat)
        hidden = self.layout.hidden_part(flat)[:, self.slot] * (~first).unsqueeze(1)
        return self.cell(self.inputs(state, prev), hidden)

    def forward(self, observations: torch.Tensor) -> torch.Tensor:
        if observations.dim() == 3:
            return self.forward_sequence(observations)
        return self.readout(self.step(observations), observations[:, : self.layout.window.obs_dim])

    def forward_sequence(self, seq: torch.Tensor) -> torch.Tensor:
        p = self.sequence.split(seq)
        hidden = self._unroll(seq, p)[p.loss]
        if not p.next_step:
            return self.readout(hidden, p.state[p.loss])
        row = p.row[p.loss]
        next_state = row[:, -self.layout.window.obs_dim:]
        return self.readout(self.cell(self.inputs(next_state, row), hidden), next_state)


    def _unroll(self, seq: torch.Tensor, p: SequenceParts) -> torch.Tensor:
        """The GRU outputs over the sequence's steps, from its stored state at step 0.

        A batch's current-step and next-step sequences differ only in their ``next`` flag, so they unroll
        to the same outputs. SAC asks for the actor's current-step features (with gradients) and then,
        before the actor's weights change, for its next-step features without gradients: that second
        request reuses the first unroll, exactly (the same inputs, and the same weights: their version
        counters, and ``forget`` after every step of the actor's optimiser, which ``CarrySACPolicy`` hooks,
        because fused Adam leaves the counters alone). Every other request unrolls.
        An unroll that will be backpropagated through and has at least ``HAND_BACKWARD_STEPS`` steps runs
        through ``metazoo.gru.unroll`` (the same numbers up to float rounding, a cheaper backward); any other
        through ``nn.GRU``.
        """
        versions = parameter_versions(self)
        kept, self._kept = self._kept, None
        if (kept is not None and p.next_step and not torch.is_grad_enabled() and kept[0] == versions
                and kept[1].shape == seq.shape and torch.equal(kept[1][..., :-1], seq[..., :-1])):
            return kept[2]
        inputs, start = self.inputs(p.state, p.prev), p.hidden[:, self.slot]
        if torch.is_grad_enabled() and seq.shape[1] >= HAND_BACKWARD_STEPS:
            out = unroll(self.gru, inputs, start)
        else:
            out, _ = self.gru(inputs, start[None].contiguous())
        if not p.next_step:
            self._kept = (versions, seq.detach(), out.detach())
        return out


class _Carrier:
    """What SAC's and PPO's carrying policies share: ``carry`` for ``CarryObservation``, and ``predict``."""

    device: torch.device

    def carry_extractors(self) -> tuple[RecurrentFeatures, RecurrentFeatures]:
        """The actor's and the critic's extractors (the same one when they share it)."""
        raise NotImplementedError

    @torch.no_grad()
    def carry(self, observations: np.ndarray) -> np.ndarray:
        """Every slot's hidden state after the step of ``observations`` (B, slots * hidden)."""
        flat = torch.as_tensor(np.asarray(observations, dtype=np.float32), device=self.device)
        flat = flat.reshape(len(flat), -1)
        actor, critic = self.carry_extractors()
        states = [actor.step(flat), actor.step(flat) if critic is actor else critic.step(flat)]
        return torch.cat(states, dim=1).cpu().numpy()

    def predict(self, observation: np.ndarray, state: Any = None, episode_start: np.ndarray | None = None,
                deterministic: bool = False) -> tuple[np.ndarray, np.ndarray | None]:
        """Actions, and the carried state to pass back with the next observations.

        Given a ``state`` (the caller carries it: evaluation), it replaces the observations' slots;
        without one, the slots the observations hold are used (the attached training env writes them).
        """
        if state is not None:
            observation = self.carry_extractors()[0].layout.with_hidden(observation, state)
        actions, _ = super().predict(observation, None, episode_start, deterministic)  # type: ignore[misc]
        if state is None and episode_start is None:  # SB3's own collection: the attached env carries the state
            return actions, None
        return actions, self.carry(observation)


class CarrySACPolicy(_Carrier):
    """Mixin for an SB3 ``SACPolicy`` whose actor and critics have ``RecurrentFeatures`` extractors.

    Put it first in the bases. It numbers the slots (actor ``ACTOR_SLOT``, critic and critic target
    ``CRITIC_SLOT``), gives ``carry`` to ``CarryObservation`` and carries the state through ``predict``.
    """

    actor: Any
    critic: Any

    def make_actor(self, features_extractor: BaseFeaturesExtractor | None = None) -> Any:
        actor = super().make_actor(features_extractor)  # type: ignore[misc]
        actor.features_extractor.slot = ACTOR_SLOT
        return actor

    def make_critic(self, features_extractor: BaseFeaturesExtractor | None = None) -> Any:
        critic = super().make_critic(features_extractor)  # type: ignore[misc]
        critic.features_extractor.slot = CRITIC_SLOT
        return critic

    def _build(self, lr_schedule: Any) -> None:
        super()._build(lr_schedule)  # type: ignore[misc]
        self.actor.optimizer.register_step_post_hook(self.actor.features_extractor.forget)
        self.critic.optimizer.register_step_post_hook(self.critic.features_extractor.forget)

    def carry_extractors(self) -> tuple[RecurrentFeatures, RecurrentFeatures]:
        return self.actor.features_extractor, self.critic.features_extractor


class CarryPPOPolicy(_Carrier):
    """Mixin for an SB3 ``ActorCriticPolicy`` with ``RecurrentFeatures`` extractors (see ``CarrySACPolicy``).

    Separate policy and value extractors use the actor and critic slots; a shared one the actor's.
    """

    pi_features_extractor: Any
    vf_features_extractor: Any

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        if self.vf_features_extractor is not self.pi_features_extractor:
            self.vf_features_extractor.slot = CRITIC_SLOT
        for extractor in {id(e): e for e in self.carry_extractors()}.values():
            self.optimizer.register_step_post_hook(extractor.forget)  # type: ignore[attr-defined]

    def carry_extractors(self) -> tuple[RecurrentFeatures, RecurrentFeatures]:
        return self.pi_features_extractor, self.vf_features_extractor


class SequenceRolloutBuffer(RolloutBuffer):
    """PPO's rollout buffer for carried states: minibatches of sequences (the design of sb3-contrib's RecurrentPPO).

    Each env's rollout is cut at trial starts and every ``chunk_length`` steps; a piece starts from the
    hidden state its first observation carried (written while acting, with the rollout's weights) and is
    unrolled once per minibatch and epoch, the embeddings recomputed over the piece. A minibatch holds
    ``batch_size // chunk_length`` pieces (``SequenceLayout`` sequences, padding outside the loss mask), and
    the actions, values, log-probabilities, advantages and returns of their steps only.
    """

    def __init__(self, buffer_size: int, observation_space: gym.spaces.Space, action_space: gym.spaces.Space,
                 device: torch.device | str = "auto", gae_lambda: float = 1, gamma: float = 0.99, n_envs: int = 1,
                 *, layout: CarryLayout, chunk_length: int) -> None:
        self.layout, self.chunk_length = layout, chunk_length
        self.sequence = SequenceLayout.of(layout)
        super().__init__(buffer_size, observation_space, action_space, device, gae_lambda, gamma, n_envs)

    def pieces(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Positions (P, chunk_length) and envs (P,) of the rollout's pieces, and their step masks."""
        flat = torch.as_tensor(self.observations.reshape(-1, self.layout.size))
        first = self.layout.step(flat)[2].numpy().reshape(self.buffer_size, self.n_envs)
        first[0] = True
        envs, starts, lengths = [], [], []
        for e in range(self.n_envs):
            begins = np.flatnonzero(first[:, e])
            for begin, end in zip(begins, [*begins[1:], self.buffer_size], strict=True):
                for s in range(begin, end, self.chunk_length):
                    envs.append(e)
                    starts.append(s)
                    lengths.append(min(self.chunk_length, end - s))
        steps = np.arange(self.chunk_length)[None, :]
        pos = np.minimum(np.array(starts)[:, None] + steps, self.buffer_size - 1)
        return pos, np.array(envs), steps < np.array(lengths)[:, None]

    def get(self, batch_size: int | None = None):
        assert self.full, ""
        pos, envs, mask = self.pieces()
        env = np.broadcast_to(envs[:, None], pos.shape)
        flat = torch.as_tensor(self.observations[pos, env].reshape(-1, self.layout.size))
        state, prev, _ = self.layout.step(flat)
        shape = (*pos.shape, -1)
        keep = mask[..., None]
        seq = self.sequence.join(state.numpy().reshape(shape) * keep, prev.numpy().reshape(shape) * keep,
                                 np.zeros((*pos.shape, self.layout.window.row_dim), dtype=np.float32),
                                 self.layout.hidden_part(flat).reshape(*pos.shape, -1).numpy() * keep,
                                 mask.astype(np.float32), mask.astype(np.float32), next_step=False)
        per_batch = max(1, (batch_size or self.buffer_size * self.n_envs) // self.chunk_length)
        order = np.random.permutation(len(pos))
        for i in range(0, len(order), per_batch):
            idx = order[i:i + per_batch]
            p, e, m = pos[idx], env[idx], mask[idx]
            data = (seq[idx], self.actions[p, e][m].astype(np.float32, copy=False), self.values[p, e][m],
                    self.log_probs[p, e][m], self.advantages[p, e][m], self.returns[p, e][m])
            yield RolloutBufferSamples(*tuple(map(self.to_torch, data)))


class RecurrentSACPolicy(CarrySACPolicy, WindowSACPolicy):
    """SB3's SAC policy with carried recurrent states; its critic skips the extractor's backward in the actor loss."""


class RecurrentActorCriticPolicy(CarryPPOPolicy, ActorCriticPolicy):
    """SB3's PPO policy with carried recurrent states."""


__all__ = [
    "ACTOR_SLOT",
    "CRITIC_SLOT",
    "CarryLayout",
    "CarryLink",
    "CarryObservation",
    "CarryPPOPolicy",
    "CarrySACPolicy",
    "RecurrentActorCriticPolicy",
    "RecurrentFeatures",
    "RecurrentSACPolicy",
    "SequenceLayout",
    "SequenceParts",
    "SequenceReplayBuffer",
    "SequenceRolloutBuffer",
    "find_carry_env",
]
