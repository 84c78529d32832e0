"""VariBAD: the sequential KL, the trial-long belief, re-encoding in the SAC buffer, and CLI smoke runs."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from conftest import run_smoke
from metazoo_varibad.config import VariBADConfig
from metazoo_varibad.method import BeliefObservation, BeliefReplayBuffer, TrialStore, VariBAD
from metazoo_varibad.networks import BeliefEncoder, VariBADVAE, gaussian_kl, kl_to_previous
from stable_baselines3.common.save_util import load_from_pkl, save_to_pkl
from torch.distributions import Normal, kl_divergence

from metazoo import plugins
from metazoo.apps.testing import check_method
from metazoo.envs import make_vec_env, spec_of
from metazoo.experiment import resolve
from metazoo.history import transition_rows
from metazoo.interfaces import AgentInfo

SMALL = VariBADConfig(latent_dim=3, hidden_size=16, batch_trials=2, subsample_elbos=5, subsample_decodes=5,
                      update_every=16, decode_state=True)


@pytest.fixture(scope="module")
def pendulum():
    sampler = plugins.registry().get("task_sampler", "pendulum")(
        plugins.registry().get("task_sampler", "pendulum").config_model())
    return sampler, spec_of(sampler, "continuous")


def test_kl_to_previous_posterior_matches_the_analytic_gaussian_formula():
    torch.manual_seed(0)
    mean, logvar = torch.randn(2, 4, 3), torch.randn(2, 4, 3)
    kl = kl_to_previous(mean, logvar)
    std = torch.exp(0.5 * logvar)
    expected = kl_divergence(Normal(mean[:, 1:], std[:, 1:]), Normal(mean[:, :-1], std[:, :-1])).sum(-1)
    first = kl_divergence(Normal(mean[:, 0], std[:, 0]), Normal(torch.zeros(3), torch.ones(3))).sum(-1)
    assert torch.allclose(kl[:, 1:], expected, atol=1e-5) and torch.allclose(kl[:, 0], first, atol=1e-5)
    # closed form by hand for one pair: 0.5 (log s_p^2/s_q^2 - 1 + s_q^2/s_p^2 + (m_q - m_p)^2 / s_p^2)
    by_hand = 0.5 * (np.log(4.0) - 1 + 0.25 + 1.0 / 4.0)
    got = gaussian_kl(torch.tensor([1.0]), torch.tensor([0.0]), torch.tensor([0.0]), torch.log(torch.tensor([4.0])))
    assert abs(float(got) - by_hand) < 1e-6


def _original_kl_sum(mean: torch.Tensor, logvar: torch.Tensor, lengths: torch.Tensor) -> torch.Tensor:
    """The original's KL term (vae.py, ``compute_kl_loss`` then ``compute_loss``), written out: for every trial
    and every prefix k <= its length, 0.5 (sum log S - sum log E - K + sum E / S + sum (m - mu)^2 / S) with
    (mu, E) belief k and (m, S) belief k-1 (the prior N(0, I) before belief 0); summed over prefixes and trials."""
    total = torch.zeros((), dtype=torch.float64)
    for b, n in enumerate(lengths.tolist()):
        for k in range(n + 1):
            mu, log_e = mean[b, k].double(), logvar[b, k].double()
            m = mean[b, k - 1].double() if k else torch.zeros_like(mu)
            log_s = logvar[b, k - 1].double() if k else torch.zeros_like(mu)
            total += 0.5 * (log_s.sum() - log_e.sum() - len(mu) + (log_e.exp() / log_s.exp()).sum()
                            + ((m - mu) ** 2 / log_s.exp()).sum())
    return total


def test_elbo_kl_term_is_summed_over_prefixes_and_trials_as_the_original(pendulum):
    _, spec = pendulum
    torch.manual_seed(1)
    vae = VariBADVAE(spec, SMALL.model_copy(update={"subsample_elbos": 0, "subsample_decodes": 0}))
    rows, lengths = torch.randn(3, 6, spec.transition_dim), torch.tensor([6, 4, 5])
    losses = vae.losses(rows, lengths)
    mean, logvar = vae.encoder.prefix_beliefs(rows)
    assert torch.isclose(losses["kl"].double(), _original_kl_sum(mean, logvar, lengths), rtol=1e-5)
    assert torch.isclose(losses["total"], losses["reward"] + losses["state"] + 0.1 * losses["kl"], rtol=1e-5)


def test_subsampled_elbo_terms_are_distinct_prefixes_of_each_trial(pendulum):
    _, spec = pendulum
    torch.manual_seed(2)
    # 7 ELBO terms of a 6-step trial: drawn without replacement, they are its 7 prefixes, each once
    vae = VariBADVAE(spec, SMALL.model_copy(update={"subsample_elbos": 7, "subsample_decodes": 3}))
    rows, lengths = torch.randn(2, 6, spec.transition_dim), torch.tensor([6, 6])
    mean, logvar = vae.encoder.prefix_beliefs(rows)
    for _ in range(3):
        assert torch.isclose(vae.losses(rows, lengths)["kl"].double(), _original_kl_sum(mean, logvar, lengths),
                             rtol=1e-5)
    idx, ok = VariBADVAE.elbo_indices(torch.tensor([9, 2]), 4, span=9)
    assert len(set(idx[0].tolist())) == 4 and idx.max() <= 9 and ok.all()  # distinct where there are enough
    assert idx[1].max() <= 2  # a trial with 3 prefixes repeats some, within its own length
    targets, valid = VariBADVAE.decode_indices(torch.tensor([9, 2]), 4, 5, span=9)
    assert targets.shape == (2, 4, 5) and targets[1].max() <= 1 and valid.all()
    assert len({tuple(t) for t in targets[0].tolist()}) > 1  # each ELBO term decodes its own targets


def test_gru_starts_with_the_originals_orthogonal_weights_and_zero_biases(pendulum):
    _, spec = pendulum
    gru = BeliefEncoder(spec, latent_dim=3, hidden_size=16).rnn.gru
    for name, param in gru.named_parameters():
        if name.startswith("bias"):
            assert torch.equal(param, torch.zeros_like(param))
        else:  # (3H, in): orthonormal rows or columns, whichever are fewer
            gram = param @ param.T if param.shape[0] <= param.shape[1] else param.T @ param
            assert torch.allclose(gram, torch.eye(len(gram)), atol=1e-5)


def test_gru_unroll_gives_nn_grus_outputs_and_gradients(pendulum):
    _, spec = pendulum
    torch.manual_seed(4)
    rnn = BeliefEncoder(spec, latent_dim=3, hidden_size=16).rnn
    for p in rnn.gru.parameters():  # non-zero biases, so that each one's gradient path is checked
        torch.nn.init.normal_(p, std=0.5)
    rows = torch.randn(3, 7, spec.transition_dim)
    params = [rows.requires_grad_(), *rnn.parameters()]
    weights = torch.randn(3, 8, 16)  # a loss that weighs every hidden state differently
    mine = rnn(rows)
    reference, _ = rnn.gru(rnn.embed(rows))
    assert torch.equal(mine[:, 0], torch.zeros(3, 16))
    assert torch.allclose(mine[:, 1:], reference, atol=1e-6)
    got = torch.autograd.grad((mine * weights).sum(), params)
    want = torch.autograd.grad((reference * weights[:, 1:]).sum(), params)
    for g, w in zip(got, want, strict=True):
        assert torch.allclose(g, w, atol=1e-5), (g - w).abs().max()


def test_belief_survives_an_episode_boundary_inside_a_trial_but_not_a_task_change(pendulum):
    sampler, spec = pendulum
    torch.manual_seed(2)
    encoder = BeliefEncoder(spec, latent_dim=3, hidden_size=16)
    store = TrialStore(10)
    venv = BeliefObservation(make_vec_env(sampler, sampler.task_sets()["train"], n_envs=1, action_kind="continuous",
                                          episodes_per_trial=2, seed=0), spec, encoder, store)
    prior = torch.cat(encoder.belief(torch.zeros(16)), -1).detach().numpy()
    obs = venv.reset()
    assert np.allclose(obs[0, spec.obs_dim:], prior)
    rng = np.random.default_rng(0)
    boundaries = []
    for t in range(2 * sampler.horizon):
        obs, _, done, infos = venv.step(rng.uniform(-2, 2, size=(1, 1)).astype(np.float32))
        assert infos[0]["trial_step"] == t
        if done[0]:
            boundaries.append((infos[0]["trial_done"], obs[0, spec.obs_dim:].copy(), venv.history.hidden.clone()))
            if not infos[0]["trial_done"]:
                assert len(store) == 0  # the trial is still open
    (mid_done, mid_belief, mid_hidden), (end_done, end_belief, end_hidden) = boundaries
    assert not mid_done and end_done
    assert not np.allclose(mid_belief, prior, atol=1e-3) and mid_hidden.abs().sum() > 0  # kept across the episode
    assert np.allclose(end_belief, prior) and end_hidden.abs().sum() == 0  # reset at the task change
    assert len(store) == 1 and store.trials[0].shape == (2 * sampler.horizon, spec.transition_dim)
    # the incremental hidden state equals one GRU pass over the stored trial
    rows = torch.as_tensor(store.trials[0])[None, : sampler.horizon]
    assert torch.allclose(encoder.rnn(rows)[0, -1], mid_hidden[0], atol=1e-5)


def _training_env(method: VariBAD, sampler, seed: int):
    """``method``'s training pipeline over two Pendulum envs with trials of two episodes."""
    return method.wrap_env(make_vec_env(sampler, sampler.task_sets()["train"], n_envs=2, action_kind="continuous",
                                        episodes_per_trial=2, seed=seed), training=True)


def test_vae_update_mid_trial_reencodes_the_open_trials_with_the_new_weights(pendulum):
    sampler, spec = pendulum
    torch.manual_seed(5)
    method = VariBAD(SMALL, spec=spec, seed=0)
    venv = _training_env(method, sampler, seed=3)
    rng = np.random.default_rng(2)
    method.store.add(rng.normal(size=(30, spec.transition_dim)).astype(np.float32))
    obs, rows = venv.reset(), []
    for _ in range(50):  # mid-trial: 50 of 400 steps
        action = rng.uniform(-2, 2, size=(2, 1)).astype(np.float32)
        new_obs, reward, _, _ = venv.step(action)
        rows.append(transition_rows(obs[:, :spec.obs_dim], action, reward, new_obs[:, :spec.obs_dim], spec))
        obs = new_obs
    carried_before = venv.history.hidden.clone()
    assert method.train_vae()
    trials = torch.as_tensor(np.stack(rows, axis=1))
    with torch.no_grad():
        expected = method.vae.encoder.rnn(trials)[:, -1]
        beliefs = method.vae.encoder.flat_beliefs(trials)[:, -1].numpy()
    assert torch.allclose(venv.history.hidden, expected, atol=1e-5)
    assert not torch.allclose(carried_before, expected, atol=1e-3)  # the weights did change
    assert np.allclose(venv.current_observations()[:, spec.obs_dim:], beliefs, atol=1e-5)
    assert np.allclose(venv.current_observations()[:, :spec.obs_dim], obs[:, :spec.obs_dim])


def test_cpu_preset_gives_the_vae_hundreds_of_updates():
    for method in ("varibad", "vi-hn"):
        for family in ("pendulum", "cartpole", "halfcheetah-volume", "halfcheetah-direction"):
            exp = resolve(method=method, agent="sac", family=family, preset="cpu")
            updates = exp.settings.total_steps // exp.method.update_every * exp.method.updates
            assert 500 <= updates <= 2000, (method, family, updates)


def _sac_buffer(pendulum, size: int):
    """A VariBAD method, its two-env training env and an empty SAC belief buffer of ``size`` transitions."""
    sampler, spec = pendulum
    torch.manual_seed(3)
    method = VariBAD(SMALL, spec=spec, seed=0)
    venv = _training_env(method, sampler, seed=1)
    kwargs = method.agent_kwargs(AgentInfo("sac", False, ("continuous",)))["algo_kwargs"]
    buffer = BeliefReplayBuffer(size, venv.observation_space, venv.action_space, "cpu", n_envs=2,
                                **kwargs["replay_buffer_kwargs"])
    buffer.encoder = method.vae.encoder
    return method, venv, buffer


def test_sac_buffer_reencodes_beliefs_with_the_current_encoder(pendulum):
    spec = pendulum[1]
    method, venv, buffer = _sac_buffer(pendulum, 1000)
    rng = np.random.default_rng(1)
    obs, seen, seen_next = venv.reset(), [], []
    for _ in range(230):  # crosses an episode boundary inside the trial
        action = rng.uniform(-1, 1, size=(2, 1)).astype(np.float32)  # low=-2, high=2: env action = 2 x
        new_obs, reward, done, infos = venv.step(2 * action)
        nxt = new_obs.copy()
        for i in np.flatnonzero(done):
            nxt[i] = infos[i]["terminal_observation"]
        buffer.add(obs, nxt, action, reward, done, infos)
        seen.append(obs.copy())
        seen_next.append(nxt.copy())
        obs = new_obs
    assert buffer.observations.shape[-1] == spec.obs_dim  # no belief or window stored per transition
    inds = np.array([0, 5, 199, 200, 229])
    np.random.seed(4)
    samples = buffer._get_samples(inds)
    np.random.seed(4)
    envs = np.random.randint(0, high=2, size=(len(inds),))
    expected = np.stack([seen[t][e] for t, e in zip(inds, envs, strict=True)])
    expected_next = np.stack([seen_next[t][e] for t, e in zip(inds, envs, strict=True)])
    assert np.allclose(samples.observations.numpy(), expected, atol=1e-5)
    assert np.allclose(samples.next_observations.numpy(), expected_next, atol=1e-5)
    with torch.no_grad():  # a VAE update: cached beliefs go stale and are recomputed with the new weights
        for p in method.vae.encoder.parameters():
            p.add_(0.1)
    method.vae.encoder.version += 1
    np.random.seed(4)
    fresh = buffer._get_samples(inds).observations.numpy()
    assert not np.allclose(fresh[:, spec.obs_dim:], expected[:, spec.obs_dim:], atol=1e-3)
    e, t = envs[2], inds[2]
    rows, _ = buffer._windows(np.array([t - 1]), np.array([e]), np.array([t]))
    with torch.no_grad():
        direct = method.vae.encoder.flat_beliefs(torch.as_tensor(rows))[0, t].numpy()
    assert np.allclose(fresh[2, spec.obs_dim:], direct, atol=1e-5)


def test_vae_trains_from_its_store_and_state_round_trips(pendulum):
    _, spec = pendulum
    method = VariBAD(SMALL, spec=spec, seed=0)
    assert method.train_vae() == {}
    rng = np.random.default_rng(0)
    for _ in range(3):
        method.store.add(rng.normal(size=(20, spec.transition_dim)).astype(np.float32))
    first = method.train_vae()["total"]
    for _ in range(30):
        last = method.train_vae()["total"]
    assert method.updates == 31 and method.vae.encoder.version == 31 and np.isfinite(last)
    assert method.summary() == {"vae_updates": 31}
    copy = VariBAD(SMALL, spec=spec, seed=5)
    copy.load_state_dict(method.state_dict())
    assert copy.updates == 31 and copy.vae.encoder.version == 31 and first > 0
    probe = torch.randn(1, 4, spec.transition_dim)
    assert torch.equal(copy.vae.encoder.flat_beliefs(probe), method.vae.encoder.flat_beliefs(probe))


@pytest.mark.parametrize("agent", ["ppo", "sac"])
def test_method_contract(agent):
    check_method(VariBAD, SMALL, agent=agent, steps=48)


@pytest.mark.parametrize(("agent", "family"), [("sac", "pendulum"), ("sac", "cartpole"), ("ppo", "pendulum"),
                                               ("ppo", "cartpole")])
def test_cli_smoke_and_the_vae_update_count_in_the_results(tmp_path, agent, family):
    results = run_smoke(tmp_path, "varibad", agent, family)
    updates = results["method_summary"]["vae_updates"]
    per_call = resolve(method="varibad", agent=agent, family=family, preset="cpu").method.updates
    assert updates % per_call == 0  # the cpu preset's gradient steps per VAE call
    if (agent, family) == ("sac", "pendulum"):
        # one env: the first trial (2 x 200 steps) ends at step 400, the run's one VAE call (update_every 400)
        assert updates == 8


@pytest.mark.parametrize("method", ["varibad", "vi-hn"])
@pytest.mark.parametrize("agent", ["ppo", "sac"])
@pytest.mark.parametrize("family", ["pendulum", "cartpole"])
def test_the_cpu_preset_gives_the_vae_about_the_updates_of_every_other_learned_model(method, agent, family):
    """The VAE's schedule is per env step, so PPO's 200k-step Pendulum budget would give it 6.7x the 600
    updates a 30k-step run gets unless its preset scales the schedule down."""
    exp = resolve(method=method, agent=agent, family=family, preset="cpu")
    planned = exp.settings.total_steps // exp.method.update_every * exp.method.updates
    assert 400 <= planned <= 800, (method, agent, family, planned)


def test_sac_buffer_beliefs_never_reach_across_pos_after_the_ring_wraps(pendulum):
    size, total = 64, 150  # one trial, wrapped: 32 positions per env, position pos holds step 150 - 32
    method, venv, buffer = _sac_buffer(pendulum, size)
    rng = np.random.default_rng(1)
    obs, seen = venv.reset(), []
    for _ in range(total):
        action = rng.uniform(-1, 1, size=(2, 1)).astype(np.float32)
        new_obs, reward, done, infos = venv.step(2 * action)
        buffer.add(obs, new_obs, action, reward, done, infos)
        seen.append(new_obs[1, pendulum[1].obs_dim:].copy())
        obs = new_obs
    assert buffer.full and buffer.pos == total % size
    at, env = np.array([buffer.pos]), np.array([1])
    assert np.array_equal(buffer.beliefs(at, env)[1][0], seen[total - buffer.buffer_size])  # until an update: as seen
    method.vae.encoder.version += 1  # an update: the cut trial is re-encoded from its oldest stored transition
    for offset in (0, 8):  # the oldest stored transition, and one 8 steps after it
        at = np.array([(buffer.pos + offset) % size])
        before, after = buffer.beliefs(at, env)
        rows, _ = buffer._windows(at, env, np.array([offset + 1]))  # the stored part of the trial only
        with torch.no_grad():
            direct = method.vae.encoder.flat_beliefs(torch.as_tensor(rows))[0].numpy()
        assert np.allclose(after[0], direct[offset + 1], atol=1e-5)
        assert np.allclose(before[0], direct[offset], atol=1e-5)


def _fill(venv, buffer, steps: int, seed: int) -> tuple[list[np.ndarray], list[list[list[np.ndarray]]]]:
    """``steps`` random steps of ``venv`` into ``buffer``: the observations acted on (with their beliefs) and,
    per env, its trials as lists of transition rows (what the encoder reads), as the test saw them."""
    spec, rng = venv.spec, np.random.default_rng(seed)
    obs, seen, trials = venv.reset(), [], [[[]] for _ in range(venv.num_envs)]
    for _ in range(steps):
        action = rng.uniform(-1, 1, size=(venv.num_envs, 1)).astype(np.float32)
        new_obs, reward, done, infos = venv.step(2 * action)
        nxt = new_obs.copy()
        for i in np.flatnonzero(done):
            nxt[i] = infos[i]["terminal_observation"]
        buffer.add(obs, nxt, action, reward, done, infos)
        rows = transition_rows(obs[:, :spec.obs_dim], 2 * action, reward, nxt[:, :spec.obs_dim], spec)
        for i in range(venv.num_envs):
            trials[i][-1].append(rows[i])
            if done[i] and infos[i]["trial_done"]:
                trials[i].append([])
        seen.append((obs.copy(), nxt.copy()))
        obs = new_obs
    return seen, trials


def _from_scratch(encoder, trials: list[list[list[np.ndarray]]]) -> tuple[np.ndarray, np.ndarray]:
    """(steps, envs, 2L) beliefs before and after each transition, each trial prefix encoded by a fresh pass."""
    before, after = [], []
    for env_trials in trials:
        b, a = [], []
        for trial in filter(None, env_trials):
            with torch.no_grad():
                flat = encoder.flat_beliefs(torch.as_tensor(np.stack(trial))[None])[0].numpy()
            b.append(flat[:-1])
            a.append(flat[1:])
        before.append(np.concatenate(b))
        after.append(np.concatenate(a))
    return np.stack(before, axis=1), np.stack(after, axis=1)


@pytest.mark.parametrize("reencode_rows", [400, 1 << 15])  # one trial per GRU unroll, and all at once
def test_sac_buffer_beliefs_equal_fresh_encodings_of_each_trial_prefix_before_and_after_a_vae_update(
        pendulum, reencode_rows):
    method, venv, buffer = _sac_buffer(pendulum, 1000)
    buffer.reencode_rows = reencode_rows
    o, steps = pendulum[1].obs_dim, 470  # two envs, each a whole trial (400 steps) and the start of the next
    seen, trials = _fill(venv, buffer, steps, seed=6)
    # what the policy saw when acting is what is stored, bit for bit, and it is each prefix's belief
    assert np.array_equal(buffer.belief[:steps], np.stack([s[0][:, o:] for s in seen]))
    assert np.array_equal(buffer.next_belief[:steps], np.stack([s[1][:, o:] for s in seen]))
    before, after = _from_scratch(method.vae.encoder, trials)
    assert np.allclose(buffer.belief[:steps], before, atol=1e-5)
    assert np.allclose(buffer.next_belief[:steps], after, atol=1e-5)
    assert len(method.store) == 2 and method.train_vae()  # a real VAE update
    pos, env = np.repeat(np.arange(steps), 2), np.tile([0, 1], steps)
    got_before, got_after = buffer.beliefs(pos, env)
    assert buffer.belief_version == method.vae.encoder.version == SMALL.updates
    new_before, new_after = _from_scratch(method.vae.encoder, trials)
    assert not np.allclose(new_after, after, atol=1e-3)  # the update did change the beliefs
    assert np.allclose(got_before, new_before.reshape(-1, new_before.shape[-1]), atol=1e-5)
    assert np.allclose(got_after, new_after.reshape(-1, new_after.shape[-1]), atol=1e-5)


def test_sac_buffer_beliefs_survive_a_checkpoint_and_follow_the_resumed_encoder(pendulum, tmp_path, monkeypatch):
    method, venv, buffer = _sac_buffer(pendulum, 1000)
    _fill(venv, buffer, 420, seed=7)
    method.train_vae()
    pos, env = np.arange(420), np.zeros(420, dtype=np.int64)
    kept = buffer.beliefs(pos, env)  # re-encoded with the updated VAE
    save_to_pkl(tmp_path / "replay_buffer.pkl", buffer)
    torch.save(method.state_dict(), tmp_path / "method.pt")
    resumed = VariBAD(SMALL, spec=pendulum[1], seed=9)
    resumed.load_state_dict(torch.load(tmp_path / "method.pt", weights_only=False))
    loaded = load_from_pkl(tmp_path / "replay_buffer.pkl")
    assert loaded.encoder is None  # never pickled
    loaded.encoder = resumed.vae.encoder
    with monkeypatch.context() as patch:  # the checkpointed beliefs are current: nothing is re-encoded
        patch.setattr(BeliefReplayBuffer, "reencode", lambda self: pytest.fail("re-encoded a current buffer"))
        for got, want in zip(loaded.beliefs(pos, env), kept, strict=True):
            assert np.array_equal(got, want)
    resumed.store.add(np.random.default_rng(8).normal(size=(30, pendulum[1].transition_dim)).astype(np.float32))
    assert resumed.train_vae()  # the resumed VAE's next update re-encodes the loaded buffer with its weights
    rows, _ = loaded._windows(np.array([399]), np.array([0]), np.array([400]))
    with torch.no_grad():
        direct = resumed.vae.encoder.flat_beliefs(torch.as_tensor(rows))[0].numpy()
    assert np.allclose(loaded.beliefs(pos[:400], env[:400])[1], direct[1:], atol=1e-5)


def test_sac_learning_through_vae_updates_stores_the_beliefs_a_fresh_encoding_gives(pendulum):
    sampler, spec = pendulum
    torch.manual_seed(6)
    method = VariBAD(SMALL.model_copy(update={"update_every": 100}), spec=spec, seed=0)
    venv = method.wrap_env(make_vec_env(sampler, sampler.task_sets()["train"], n_envs=1, action_kind="continuous",
                                        episodes_per_trial=2, seed=4), training=True)
    agent_cls = plugins.registry().get("agent", "sac")
    config = agent_cls.config_model(learning_starts=50, batch_size=16, buffer_size=1000, net_arch=[8])
    agent = agent_cls(config, venv, seed=0, **method.agent_kwargs(AgentInfo("sac", False, ("continuous",))))
    steps = 650  # VAE calls at steps 400 (the first trial has ended), 500 and 600, then 50 steps of acting
    agent.learn(steps, method.callbacks())
    buffer = agent.model.replay_buffer
    assert method.updates == 3 * SMALL.updates and buffer.belief_version == method.vae.encoder.version
    assert np.array_equal(buffer.window_count[:steps, 0], np.arange(steps) % 400)
    rows = transition_rows(buffer.observations[:steps, 0], 2 * buffer.actions[:steps, 0], buffer.rewards[:steps, 0],
                           buffer.next_observations[:steps, 0], spec)  # Pendulum's actions: 2 x SB3's
    with torch.no_grad():
        fresh = [method.vae.encoder.flat_beliefs(torch.as_tensor(rows[None, a:b]))[0].numpy()
                 for a, b in ((0, 400), (400, steps))]
    assert np.allclose(buffer.belief[:steps, 0], np.concatenate([f[:-1] for f in fresh]), atol=1e-5)
    assert np.allclose(buffer.next_belief[:steps, 0], np.concatenate([f[1:] for f in fresh]), atol=1e-5)


def test_sac_buffer_pickled_without_stored_beliefs_gets_them_at_its_first_batch(pendulum):
    method, venv, buffer = _sac_buffer(pendulum, 1000)
    _fill(venv, buffer, 60, seed=9)
    state = buffer.__getstate__()
    for key in ("belief", "next_belief", "belief_version", "reencode_rows"):  # as pickled by an earlier version
        del state[key]
    state.update(belief_cache=np.zeros((buffer.buffer_size, 2, 6), np.float32), cache_version=np.zeros((500, 2)))
    old = BeliefReplayBuffer.__new__(BeliefReplayBuffer)
    old.__setstate__(state)
    old.encoder = method.vae.encoder
    pos, env = np.arange(60), np.ones(60, dtype=np.int64)
    for got, want in zip(old.beliefs(pos, env), buffer.beliefs(pos, env), strict=True):
        assert np.allclose(got, want, atol=1e-5) and np.abs(got).sum() > 0


@pytest.mark.parametrize("agent_name", ["ppo", "sac"])
def test_the_standardised_policy_input_reads_the_belief_by_the_running_statistics_of_the_beliefs_acted_on(
        pendulum, agent_name):
    """``policy_input=standardised`` (the original's norm_latent_for_policy): every features extractor of the
    policy standardises the belief columns by statistics folded in once per rollout from the observations the
    agent acted on; the default leaves them raw."""
    from metazoo_varibad.normalise import BeliefNormalizer, BeliefStatsCallback

    sampler, spec = pendulum
    raw = VariBAD(SMALL, spec=spec, seed=0)
    info = AgentInfo(agent_name, agent_name == "ppo", ("continuous",))
    assert "policy_kwargs" not in raw.agent_kwargs(info) and len(raw.callbacks()) == 1
    torch.manual_seed(7)
    method = VariBAD(SMALL.model_copy(update={"policy_input": "standardised"}), spec=spec, seed=0)
    callbacks = method.callbacks()
    assert [type(cb) for cb in callbacks].count(BeliefStatsCallback) == 1
    venv = method.wrap_env(make_vec_env(sampler, sampler.task_sets()["train"], n_envs=2, action_kind="continuous",
                                        episodes_per_trial=2, seed=4), training=True)
    agent_cls = plugins.registry().get("agent", agent_name)
    small = {"ppo": {"n_steps": 64, "batch_size": 32, "n_epochs": 1}, "sac": {"learning_starts": 50,
                                                                              "batch_size": 16, "buffer_size": 1000}}
    config = agent_cls.config_model(net_arch=[8], **small[agent_name])
    agent = agent_cls(config, venv, seed=0, **method.agent_kwargs(info))
    seen: list[np.ndarray] = []
    original_step = venv.step_wait

    def recording_step():
        result = original_step()
        seen.append(np.asarray(result[0])[:, spec.obs_dim:].copy())
        return result

    venv.step_wait = recording_step
    agent.learn(256, callbacks)
    normalisers = [m for m in agent.model.policy.modules() if isinstance(m, BeliefNormalizer)]
    assert len(normalisers) == (1 if agent_name == "ppo" else 3)  # PPO: shared by policy and value; SAC: actor,
    # critic, critic target
    beliefs = np.concatenate(seen)
    assert round(float(normalisers[0].belief_count)) == len(beliefs) == 256  # every step acted on, folded in once
    for n in normalisers:
        assert np.allclose(n.belief_mean.numpy(), beliefs.mean(0), atol=1e-4)
    obs = torch.as_tensor(venv.current_observations(), dtype=torch.float32)
    n = normalisers[0]
    features = n(obs)
    expected = (obs[:, spec.obs_dim:] - n.belief_mean) / torch.sqrt(n.belief_var + 1e-8)
    assert torch.equal(features[:, : spec.obs_dim], obs[:, : spec.obs_dim])
    assert torch.allclose(features[:, spec.obs_dim:], expected)
