"""Carried GRU states and sequence replay (metazoo.recurrent), with RMF-RL's and RNN-HN's extractors."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from metazoo_agents.agent import SACAgent
from metazoo_rmf.config import RMFConfig
from metazoo_rmf.method import RMF
from metazoo_rmf.networks import RecurrentExtractor
from metazoo_rnnhn.config import RNNHNConfig
from metazoo_rnnhn.method import RNNHN
from metazoo_rnnhn.networks import RecurrentTaskEncoder

from metazoo.apps.testing import fake_spec, fake_vec_env, small_agent_config
from metazoo.interfaces import AgentInfo, EnvSpec
from metazoo.recurrent import ACTOR_SLOT, CRITIC_SLOT, CarryLayout, SequenceReplayBuffer, find_carry_env

HORIZON, TRIAL = 8, 2  # the fake env's episodes, two per trial: 16 steps
RMF_SMALL = RMFConfig(sequence_length=5, burn_in=3, hidden_size=8,
                      action_embedding=4, reward_embedding=4, obs_embedding=4, episodes_per_trial=TRIAL)
RNNHN_SMALL = RNNHNConfig(sequence_length=5, burn_in=3, hidden_size=8,
                          task_embed_dim=5, episodes_per_trial=TRIAL)


class SpyBuffer(SequenceReplayBuffer):
    """Remembers the observations it was given, by position, to compare sampled chunks with acting."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.seen: dict[int, tuple[np.ndarray, np.ndarray]] = {}

    def add(self, obs, next_obs, action, reward, done, infos) -> None:
        self.seen[self.pos] = (np.array(obs, copy=True), np.array(next_obs, copy=True))
        super().add(obs, next_obs, action, reward, done, infos)


def _sac(method, steps: int, *, spy: bool = False) -> SACAgent:
    """A SAC agent of ``method`` that took ``steps`` random-action steps (no update: the weights stay as built)."""
    extra = method.agent_kwargs(AgentInfo.of(SACAgent))
    if spy:
        extra["algo_kwargs"]["replay_buffer_class"] = SpyBuffer
    venv = method.wrap_env(fake_vec_env("continuous", n_envs=2, episodes_per_trial=TRIAL), training=True)
    agent = SACAgent(small_agent_config(SACAgent, learning_starts=10_000, batch_size=8), venv, seed=0, **extra)
    agent.learn(steps, method.callbacks())
    return agent


def _unrolled(extractor, seen: list[np.ndarray]) -> torch.Tensor:
    """The GRU state after the observations ``seen`` (one env's, in order), unrolled from its trial's start."""
    flat = torch.as_tensor(np.concatenate(seen))
    state, prev, first = extractor.layout.step(flat)
    h = torch.zeros(1, extractor.gru.hidden_size)
    for k in range(int(torch.nonzero(first).max()), len(flat)):
        h = extractor.cell(extractor.inputs(state[k:k + 1], prev[k:k + 1]), h)
    return h[0]


METHODS = [pytest.param(RMF, RMF_SMALL, id="rmf"), pytest.param(RNNHN, RNNHN_SMALL, id="rnn-hn")]


@pytest.mark.parametrize(("method_cls", "config"), METHODS)
def test_the_state_carried_while_training_equals_an_unroll_from_the_trials_start(method_cls, config):
    torch.manual_seed(0)
    agent = _sac(method_cls(config, spec=fake_spec()), 3 * HORIZON * TRIAL + 4, spy=True)  # into the 2nd trial
    env = find_carry_env(agent.model.get_env())
    assert env is not None and env.carrier is not None
    buffer = agent.model.replay_buffer
    current = agent.model._last_obs
    policy = agent.model.policy
    with torch.no_grad():
        for extractor, slot in ((policy.actor.features_extractor, ACTOR_SLOT),
                                (policy.critic.features_extractor, CRITIC_SLOT)):
            assert extractor.slot == slot
            for e in range(2):
                seen = [buffer.seen[p][0][e:e + 1] for p in range(buffer.pos)]
                carried = torch.as_tensor(extractor.layout.hidden_part(current)[e, slot])
                assert torch.allclose(carried, _unrolled(extractor, seen), atol=1e-5)
                assert carried.abs().sum() > 0


@pytest.mark.parametrize(("method_cls", "config"), METHODS)
def test_the_state_carried_through_predict_equals_an_unroll_and_resets_with_the_trial(method_cls, config):
    torch.manual_seed(1)
    method = method_cls(config, spec=fake_spec())
    agent = _sac(method, 16)
    venv = method.wrap_env(fake_vec_env("continuous", n_envs=2, episodes_per_trial=TRIAL, seed=5), training=False)
    extractor = agent.model.policy.actor.features_extractor
    hidden = config.hidden_size
    obs, state, starts = venv.reset(), None, np.ones(2, dtype=bool)
    seen: list[list[np.ndarray]] = [[], []]
    for t in range(2 * HORIZON * TRIAL + 3):  # two trials and a bit: the state must restart at each trial
        assert not obs[:, -2 * hidden:].any()  # an evaluation env carries nothing itself
        actions, state = agent.predict(obs, state, starts, deterministic=True)
        with torch.no_grad():
            for e in range(2):
                seen[e].append(obs[e:e + 1])
                assert np.allclose(state[e, :hidden], _unrolled(extractor, seen[e]).numpy(), atol=1e-5), t
        obs, _, starts, _ = venv.step(actions)


@pytest.mark.parametrize(("method_cls", "config"), METHODS)
def test_sampled_chunks_give_the_features_seen_while_acting(method_cls, config):
    torch.manual_seed(2)
    agent = _sac(method_cls(config, spec=fake_spec()), 40, spy=True)
    buffer = agent.model.replay_buffer
    policy = agent.model.policy
    start, envs = np.arange(buffer.pos), np.zeros(buffer.pos, dtype=np.int64)
    pos, _, loss = buffer.chunks(start, envs)
    batch = buffer.samples(start, envs)
    obs = np.concatenate([buffer.seen[int(p)][0][0:1] for p in pos[loss]])
    next_obs = np.concatenate([buffer.seen[int(p)][1][0:1] for p in pos[loss]])
    with torch.no_grad():
        for extractor in (policy.actor.features_extractor, policy.critic.features_extractor,
                          policy.critic_target.features_extractor):
            assert torch.allclose(extractor(batch.observations), extractor(torch.as_tensor(obs)), atol=1e-5)
            assert torch.allclose(extractor(batch.next_observations), extractor(torch.as_tensor(next_obs)),
                                  atol=1e-5)
    assert batch.actions.shape == (int(loss.sum()), 1) == batch.rewards.shape
    expected = np.stack([buffer.rewards[int(p), 0] for p in pos[loss]])
    assert np.allclose(batch.rewards[:, 0].numpy(), expected)


@pytest.mark.parametrize(("method_cls", "config"), METHODS)
def test_next_step_features_reuse_the_current_step_unroll_only_while_it_is_exact(method_cls, config):
    torch.manual_seed(3)
    agent = _sac(method_cls(config, spec=fake_spec()), 40)
    batch = agent.model.replay_buffer.sample(16)
    extractor = agent.model.policy.actor.features_extractor

    def fresh_next() -> torch.Tensor:
        extractor._kept = None
        with torch.no_grad():
            return extractor(batch.next_observations)

    extractor(batch.observations)  # SAC's actor loss features, with gradients
    with torch.no_grad():
        reused = extractor(batch.next_observations)  # the target's, before the actor's weights change
    assert torch.equal(reused, fresh_next())
    assert extractor._kept is None  # kept for one next-step request only

    extractor(batch.observations)
    with torch.no_grad():
        for param in extractor.gru.parameters():
            param.add_(0.05)  # an optimiser step: the kept unroll is stale
        after_step = extractor(batch.next_observations)
    assert torch.equal(after_step, fresh_next()) and not torch.equal(after_step, reused)

    extractor(batch.observations)
    with_grad = extractor(batch.next_observations)  # a request that needs gradients always unrolls
    with_grad.sum().backward()
    assert extractor.gru.weight_hh_l0.grad is not None and extractor.gru.weight_hh_l0.grad.abs().sum() > 0


def _carry_reuse_checks(extractor, optimizer, obs: np.ndarray) -> None:
    """``carry``'s request for an acting step returns the forward pass's h_t while exact, and recomputes after an
    optimiser step (fused Adam: the weights change without their version counters)."""
    with torch.no_grad():
        first = extractor.step(torch.as_tensor(obs))
        assert extractor.step(torch.as_tensor(obs.copy())) is first  # equal observations, same weights: kept
        extractor.forget()
        assert torch.equal(extractor.step(torch.as_tensor(obs)), first)  # and kept is what a fresh step gives
        other = obs.copy()
        other[:, extractor.layout.window.size:] += 1.0  # another carried state h_{t-1}
        assert not torch.equal(extractor.step(torch.as_tensor(other)), first)  # other observations: a new step
        extractor.step(torch.as_tensor(obs))
    optimizer.zero_grad()
    sum(param.pow(2).sum() for param in extractor.parameters()).backward()  # a step that never calls ``step``
    optimizer.step()
    with torch.no_grad():
        after = extractor.step(torch.as_tensor(obs))
        extractor.forget()
        assert torch.equal(after, extractor.step(torch.as_tensor(obs))) and not torch.equal(after, first)


@pytest.mark.parametrize(("method_cls", "config"), METHODS)
def test_carry_reuses_the_acting_step_only_while_it_is_exact(method_cls, config):
    from metazoo_agents.agent import PPOAgent

    torch.manual_seed(4)
    method = method_cls(config, spec=fake_spec())
    sac = _sac(method, 3 * HORIZON)  # into the 2nd episode: the slots hold carried states
    assert sac.config.adam_impl == "fused"
    policy = sac.model.policy
    obs = np.asarray(sac.model._last_obs, dtype=np.float32)
    _carry_reuse_checks(policy.actor.features_extractor, policy.actor.optimizer, obs)
    _carry_reuse_checks(policy.critic.features_extractor, policy.critic.optimizer, obs)

    extra = method.agent_kwargs(AgentInfo.of(PPOAgent))
    venv = method.wrap_env(fake_vec_env("continuous", n_envs=2, episodes_per_trial=TRIAL), training=True)
    ppo = PPOAgent(small_agent_config(PPOAgent, n_envs=2, n_steps=24, batch_size=16, n_epochs=1), venv, seed=0,
                   **extra)
    ppo.learn(24, method.callbacks())
    obs = np.asarray(ppo.model._last_obs, dtype=np.float32)
    for extractor in (ppo.model.policy.pi_features_extractor, ppo.model.policy.vf_features_extractor):
        _carry_reuse_checks(extractor, ppo.model.policy.optimizer, obs)


def _synthetic_buffer(trials: list[int], size: int, chunk: int, burn_in: int) -> tuple[SequenceReplayBuffer,
                                                                                        np.ndarray]:
    """A one-env buffer fed trials of the given lengths; the state's first entry is the trial's number."""
    spec = EnvSpec(obs_dim=2, action_dim=1, action_kind="continuous", horizon=100)
    layout = CarryLayout.of(spec, 1, 2, 3)
    buffer = SequenceReplayBuffer(size, layout.space(), _box(), n_envs=1, layout=layout, chunk_length=chunk,
                                  burn_in=burn_in)
    trial_of = []
    for number, length in enumerate(trials):
        for t in range(length):
            window = np.zeros((1, 1, spec.transition_dim), dtype=np.float32)
            mask = np.full((1, 1), float(t > 0), dtype=np.float32)
            obs = layout.window.join(np.array([[number, t]]), window, mask)
            obs = np.concatenate([obs, np.full((1, 6), len(trial_of), dtype=np.float32)], axis=1)
            buffer.add(obs, obs, np.zeros((1, 1)), np.array([float(len(trial_of))]), np.array([t == length - 1]),
                       [{}])
            trial_of.append(number)
    return buffer, np.array(trial_of)


def _box():
    import gymnasium as gym

    return gym.spaces.Box(-1, 1, shape=(1,), dtype=np.float32)


@pytest.mark.parametrize("size", [64, 23])  # a buffer that holds everything, and one whose ring has wrapped
def test_chunks_stay_in_one_trial_and_the_masks_are_right(size):
    lengths = [3, 9, 1, 12, 6, 2, 10]
    chunk, burn_in = 4, 3
    buffer, trial_of = _synthetic_buffer(lengths, size, chunk, burn_in)
    total = len(trial_of)
    stored = np.arange(total)[-size:]  # absolute step numbers the ring still holds
    held = {int(s) % size: int(s) for s in stored}
    for p in range(min(size, total)):
        pos, valid, loss = buffer.chunks(np.array([p]), np.array([0]))
        steps = np.array([held.get(int(q), -1) for q in pos[0]])
        start = held[p]
        trial = trial_of[start]
        assert valid[0, 0] and all(trial_of[s] == trial for s in steps[valid[0]])  # one trial, all of it stored
        first = start - int(np.argmax(loss[0]))  # where the sequence begins: the burn-in before the chunk
        assert steps[0] == first and np.array_equal(steps[valid[0]], np.arange(first, first + valid[0].sum()))
        trial_start = max(int(np.flatnonzero(trial_of == trial)[0]), int(stored[0]))
        assert first == max(start - burn_in, trial_start)
        trial_end = min(int(np.flatnonzero(trial_of == trial)[-1]), total - 1)
        assert valid[0].sum() == trial_end - first + 1 or valid[0].all()
        assert np.array_equal(steps[loss[0]], np.arange(start, min(start + chunk, trial_end + 1)))
    batch = buffer.samples(np.arange(min(size, total)), np.zeros(min(size, total), dtype=np.int64))
    parts = buffer.sequence.split(batch.observations)
    assert torch.equal(parts.loss, torch.as_tensor(buffer.chunks(np.arange(min(size, total)),
                                                                 np.zeros(min(size, total), dtype=np.int64))[2]))
    # The stored hidden state handed over is the one at each sequence's first step; rewards are the loss steps'.
    firsts = [held.get(int(q)) for q in buffer.chunks(np.arange(min(size, total)),
                                                      np.zeros(min(size, total), dtype=np.int64))[0][:, 0]]
    assert np.allclose(parts.hidden[:, 0, 0].numpy(), firsts)
    assert len(batch.rewards) == int(parts.loss.sum()) and not parts.next_step
    assert buffer.sequence.split(batch.next_observations).next_step


def test_rnnhn_encoder_reads_only_the_history_before_the_current_state():
    spec = fake_spec()
    layout = CarryLayout.of(spec, 1, 2, 8)
    encoder = RecurrentTaskEncoder(layout.space(), spec=spec, embed_dim=5, hidden_size=8)
    extractor = RecurrentExtractor(layout.space(), layout=layout, hidden_size=8, action_embedding=4,
                                   reward_embedding=4, obs_embedding=4)
    state = torch.randn(1, spec.obs_dim)
    prev = torch.randn(1, spec.transition_dim)
    # RNN-HN's step input is the transition before s_t alone; RMF-RL's also reads s_t.
    assert torch.equal(encoder.inputs(state, prev), encoder.inputs(torch.randn(1, spec.obs_dim), prev))
    assert not torch.equal(extractor.inputs(state, prev), extractor.inputs(torch.randn(1, spec.obs_dim), prev))


@pytest.mark.parametrize("agent", ["sac", "ppo"])
@pytest.mark.parametrize(("method", "sets"), [
    ("rmf", ["method.hidden_size=8", "method.sequence_length=8", "method.burn_in=2"]),
    ("rnn-hn", ["method.hidden_size=8", "method.sequence_length=8", "method.burn_in=2"]),
])
def test_train_evaluate_and_resume_on_pendulum(tmp_path, method, sets, agent):
    import json

    import yaml
    from conftest import smoke_train

    from metazoo.cli import main

    run = tmp_path / "r"
    smoke_train(run, method, agent, "pendulum", *sets, "experiment.checkpoint_every=200")
    (run / "results.json").unlink()
    config = yaml.safe_load((run / "config.yaml").read_text())
    config["experiment"]["total_steps"] = 600
    (run / "config.yaml").write_text(yaml.safe_dump(config))
    assert main(["train", "--resume", str(run), "--quiet"]) == 0
    results = json.loads((run / "results.json").read_text())
    assert results["env_steps"]["policy"] == 600
    assert main(["evaluate", str(run), "--quiet"]) == 0
    again = json.loads((run / "evaluation.json").read_text())
    assert all(np.isfinite(r["mean"]) for r in again["regimes"].values())


@pytest.mark.parametrize(("method_cls", "config"), METHODS)
def test_ppo_pieces_cover_the_rollout_once_within_trials_and_replay_the_acting_features(method_cls, config):
    from metazoo_agents.agent import PPOAgent

    torch.manual_seed(3)
    method = method_cls(config, spec=fake_spec())
    extra = method.agent_kwargs(AgentInfo.of(PPOAgent))
    venv = method.wrap_env(fake_vec_env("continuous", n_envs=2, episodes_per_trial=TRIAL), training=True)
    steps = 24
    settings = {"n_envs": 2, "n_steps": steps, "batch_size": 16, "n_epochs": 1, "learning_rate": 1e-12}
    agent = PPOAgent(small_agent_config(PPOAgent, **settings), venv, seed=0, **extra)
    agent.learn(2 * steps, method.callbacks())  # one rollout; an update too small to change the features
    buffer = agent.model.rollout_buffer
    pos, envs, mask = buffer.pieces()
    env = np.broadcast_to(envs[:, None], pos.shape)
    assert sorted(zip(pos[mask].tolist(), env[mask].tolist(), strict=True)) == [
        (t, e) for t in range(steps) for e in range(2)]
    flat = torch.as_tensor(buffer.observations[pos, env].reshape(-1, buffer.layout.size))
    first = buffer.layout.step(flat)[2].reshape(pos.shape)
    assert not (first[:, 1:] & torch.as_tensor(mask[:, 1:])).any()  # a trial's first step only begins a piece
    assert mask.sum(1).max() <= config.sequence_length
    np.random.seed(0)
    (batch,) = list(buffer.get(batch_size=10**6))
    np.random.seed(0)
    order = np.random.permutation(len(pos))
    acting = buffer.observations[pos[order], env[order]][mask[order]]
    policy = agent.model.policy
    with torch.no_grad():
        for extractor in {policy.pi_features_extractor, policy.vf_features_extractor}:
            assert torch.allclose(extractor(batch.observations), extractor(torch.as_tensor(acting)), atol=1e-5)
    assert np.allclose(batch.returns.numpy(), buffer.returns[pos[order], env[order]][mask[order]])
