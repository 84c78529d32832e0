"""PEARL: the product-of-Gaussians posterior, the KL in the critic's gradient, the wiring into SAC / PPO."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from conftest import smoke_train
from metazoo_agents.agent import PPOAgent, SACAgent
from metazoo_pearl.buffer import task_contexts
from metazoo_pearl.config import PearlConfig
from metazoo_pearl.method import Pearl
from metazoo_pearl.networks import PearlExtractor, PosteriorEncoder, kl_to_prior, observation_noise

from metazoo.apps.testing import check_method, fake_spec, fake_vec_env, small_agent_config
from metazoo.errors import ConfigError
from metazoo.experiment import resolve
from metazoo.interfaces import AgentInfo
from metazoo.sequences import WindowLayout, shared_rows

SMALL = PearlConfig(latent_dim=3, encoder_hidden=[16], context_size=4)


def _gauss_logpdf(z: np.ndarray, mean: np.ndarray, var: np.ndarray) -> np.ndarray:
    return -0.5 * (np.log(2 * np.pi * var) + (z - mean) ** 2 / var)


def test_posterior_is_the_closed_form_product_of_gaussians_and_empty_context_is_the_prior():
    torch.manual_seed(0)
    enc = PosteriorEncoder(input_dim=6, latent_dim=2, hidden=[8])
    window = torch.randn(3, 5, 6)
    mask = torch.tensor([[1, 1, 1, 0, 0], [1, 1, 1, 1, 1], [0, 0, 0, 0, 0]], dtype=torch.float32)
    with torch.no_grad():
        mean, var = enc(window, mask)
        mu_n, var_n = (t.double().numpy() for t in enc.factors(window))
    mean, var = mean.double().numpy(), var.double().numpy()
    for b, n in ((0, 3), (1, 5)):
        precision = (1.0 / var_n[b, :n]).sum(axis=0)
        assert np.allclose(var[b], 1.0 / precision, rtol=1e-5)
        assert np.allclose(mean[b], (mu_n[b, :n] / var_n[b, :n]).sum(axis=0) / precision, rtol=1e-5, atol=1e-6)
        # The density itself: log N(z; mean, var) - sum_n log N(z; mu_n, var_n) is the same for every z.
        z = np.linspace(-3, 3, 7)[:, None]
        gap = _gauss_logpdf(z, mean[b], var[b]) - _gauss_logpdf(z[:, None], mu_n[b, :n], var_n[b, :n]).sum(axis=1)
        assert np.allclose(gap, gap[0], atol=1e-6)
    # Masked rows are ignored: changing them does not move the posterior of a 3-row context.
    window[0, 3:] += 10.0
    with torch.no_grad():
        assert np.allclose(enc(window, mask)[0][0].numpy(), mean[0], atol=1e-6)
    assert mean[2].tolist() == [0.0, 0.0] and var[2].tolist() == [1.0, 1.0]  # empty context: N(0, I)
    assert np.allclose(kl_to_prior(torch.zeros(1, 2), torch.ones(1, 2)).numpy(), 0.0)


def _extractors(kl_weight: float = 0.1):
    spec = fake_spec()
    layout = WindowLayout.of(spec, 4)
    enc = PosteriorEncoder(input_dim=layout.row_dim, latent_dim=2, hidden=[8])
    space = layout.space()
    critic = PearlExtractor(space, layout=layout, encoder=enc, kl_weight=kl_weight)
    actor = PearlExtractor(space, layout=layout, encoder=enc, kl_weight=kl_weight, detach=True)
    obs = torch.randn(6, layout.size)
    obs[:, -4:] = torch.tensor([1.0, 1.0, 0.0, 0.0])
    return enc, critic, actor, obs, layout


def test_critic_gradient_is_critic_loss_plus_weighted_kl_and_the_actor_z_is_detached():
    torch.manual_seed(1)
    enc, critic, actor, obs, layout = _extractors(kl_weight=0.1)
    weights = torch.randn(layout.obs_dim + 2)
    torch.manual_seed(2)
    (critic(obs) * weights).sum().backward()
    got = [p.grad.clone() for p in enc.parameters()]
    enc.zero_grad()
    torch.manual_seed(2)  # the same reparameterisation noise
    state, mean, var = critic.posterior(obs)
    z = mean + var.sqrt() * torch.randn_like(mean)
    loss = (torch.cat([state, z], dim=1) * weights).sum() + 0.1 * kl_to_prior(mean, var).mean()
    loss.backward()
    for g, p in zip(got, enc.parameters(), strict=True):
        assert torch.allclose(g, p.grad, atol=1e-6)
    enc.zero_grad()
    torch.manual_seed(2)
    without_kl = PearlExtractor(layout.space(), layout=layout, encoder=enc, kl_weight=0.0)
    (without_kl(obs) * weights).sum().backward()
    assert not all(torch.allclose(g, p.grad, atol=1e-4) for g, p in zip(got, enc.parameters(), strict=True))
    assert not actor(obs).requires_grad  # no actor loss can reach the encoder
    assert len(list(critic.parameters())) == 0  # the encoder belongs to the policy, not to the extractor


def _agent(agent_cls, method: Pearl, **agent_settings):
    extra = method.agent_kwargs(AgentInfo.of(agent_cls))
    venv = method.wrap_env(fake_vec_env("continuous", n_envs=1), training=True)
    return agent_cls(small_agent_config(agent_cls, **agent_settings), venv, seed=0, **extra)


def test_sac_wiring_one_shared_encoder_trained_only_by_the_critic_optimiser():
    method = Pearl(SMALL, spec=fake_spec())
    policy = _agent(SACAgent, method).model.policy
    enc = policy.context_encoder
    for net in (policy.actor, policy.critic, policy.critic_target):
        assert net.features_extractor.encoder is enc
    assert policy.actor.features_extractor.detach and not policy.critic.features_extractor.detach
    ids = {id(p) for p in enc.parameters()}
    critic_params = {id(p) for g in policy.critic.optimizer.param_groups for p in g["params"]}
    actor_params = {id(p) for g in policy.actor.optimizer.param_groups for p in g["params"]}
    assert ids <= critic_params and not ids & actor_params
    assert len(list(policy.critic.parameters())) == len(list(policy.critic_target.parameters()))


def test_ppo_encoder_gets_gradient_from_the_value_loss_only():
    method = Pearl(SMALL, spec=fake_spec())
    policy = _agent(PPOAgent, method).model.policy
    obs = torch.as_tensor(method.wrap_env(fake_vec_env("continuous", n_envs=1), training=True).reset())
    obs = obs.repeat(4, 1)
    actions = torch.zeros(4, 1)
    _, log_prob, _ = policy.evaluate_actions(obs, actions)
    log_prob.sum().backward()
    assert all(p.grad is None for p in policy.context_encoder.parameters())
    values, _, _ = policy.evaluate_actions(obs, actions)
    values.sum().backward()
    assert all(p.grad is not None for p in policy.context_encoder.parameters())


def test_observation_noise_is_a_fixed_standard_normal_function_of_each_observation():
    torch.manual_seed(3)
    obs, salt = torch.randn(4000, 9), torch.tensor(12345)
    noise = observation_noise(obs, 3, salt)
    assert torch.equal(noise[:7], observation_noise(obs[:7], 3, salt))  # the same in any batch
    assert torch.equal(noise[5:6], observation_noise(obs[5:6].clone(), 3, salt))
    assert not torch.equal(noise, observation_noise(obs, 3, salt + 1))
    nearby = obs.clone()
    nearby[:, 4] = torch.nextafter(nearby[:, 4], torch.tensor(10.0))  # one bit of one column
    assert (noise - observation_noise(nearby, 3, salt)).abs().mean() > 0.5
    flat = noise.flatten()
    assert abs(float(flat.mean())) < 0.05 and abs(float(flat.std()) - 1.0) < 0.05
    assert abs(float((flat > 1.0).float().mean()) - 0.1587) < 0.02  # the N(0, 1) tail, not a uniform's
    assert abs(float(torch.corrcoef(noise.T)[0, 1])) < 0.05


def test_ppo_ratio_is_exactly_one_before_the_first_update():
    method = Pearl(SMALL, spec=fake_spec())
    agent = _agent(PPOAgent, method, n_steps=32, batch_size=16, n_envs=1)
    model = agent.model
    pi, vf = model.policy.pi_features_extractor, model.policy.vf_features_extractor
    assert pi.reproducible and vf.reproducible and pi.encoder is vf.encoder
    model._setup_learn(32, callback=None)
    model.collect_rollouts(model.env, model._init_callback(None), model.rollout_buffer, n_rollout_steps=32)
    model.policy.set_training_mode(True)
    for data in model.rollout_buffer.get(16):  # what PPO.train computes on its first minibatches
        _, log_prob, _ = model.policy.evaluate_actions(data.observations, data.actions)
        ratio = torch.exp(log_prob - data.old_log_prob)
        assert torch.equal(ratio, torch.ones_like(ratio)), ratio
    with torch.no_grad():  # the policy and the value function read the same z
        obs = torch.as_tensor(model.rollout_buffer.observations[:4].reshape(4, -1))
        assert torch.equal(pi(obs), vf(obs))


@pytest.mark.parametrize("agent", ["ppo", "sac"])
def test_method_contract(agent):
    check_method(Pearl, SMALL, agent=agent, steps=48)


@pytest.mark.parametrize(("agent", "family"), [("sac", "pendulum"), ("sac", "cartpole"), ("ppo", "pendulum"),
                                               ("ppo", "cartpole")])
def test_cli_smoke(tmp_path, agent, family):
    results = smoke_train(tmp_path / "r", "pearl", agent, family, "method.context_size=4", "method.encoder_hidden=[16]",
                          learning_starts=200)
    assert results["env_steps"]["policy"] >= 400


def _filled_sac(share_rows: bool, learning_rate: float = 3e-4) -> SACAgent:
    """A PEARL SAC agent whose wrapped replay ring holds 100 random-action transitions of 2 envs."""
    method = Pearl(SMALL, spec=fake_spec())
    extra = method.agent_kwargs(AgentInfo.of(SACAgent))
    extra["algo_kwargs"]["replay_buffer_kwargs"]["share_rows"] = share_rows
    venv = method.wrap_env(fake_vec_env("continuous", n_envs=2), training=True)
    config = small_agent_config(SACAgent, n_envs=2, learning_starts=10_000, buffer_size=64,
                                learning_rate=learning_rate)
    agent = SACAgent(config, venv, seed=0, **extra)
    agent.learn(100)  # before learning_starts: no update yet
    return agent


def test_one_encoder_pass_over_the_shared_rows_gives_both_posteriors_of_the_window_passes():
    model = _filled_sac(True).model
    np.random.seed(0)
    batch = model.replay_buffer.sample(32)
    extractor = model.policy.critic.features_extractor
    shared = shared_rows(batch.observations)
    assert shared is not None and shared_rows(batch.next_observations)[0] is shared[0]
    with torch.no_grad():
        for obs in (batch.observations, batch.next_observations):
            _, mean, var = extractor.posterior(obs)
            _, window_mean, window_var = extractor.posterior(obs.clone())  # a clone has no shared rows
            assert shared_rows(obs.clone()) is None
            torch.testing.assert_close(mean, window_mean, rtol=1e-5, atol=1e-6)
            torch.testing.assert_close(var, window_var, rtol=1e-5, atol=1e-6)
    lengths = shared[0].masks.sum(dim=-1)
    assert (lengths[1] == lengths[0] + 1).any() and (lengths[0] == SMALL.context_size).any()  # growing and sliding


def _recompute_every_read_with_q_pi_on_the_weights_before_the_step(agent) -> None:
    """The reference for one SAC update: every read of a window runs the encoder over it, nothing is kept,
    except that the critic's read for the actor loss, Q(s, pi(s)), runs it with the encoder's weights from
    before the critic's step (oyster's ``task_z``)."""
    encoder = agent.model.policy.context_encoder
    state: dict = {}

    def snapshot(*_):
        state["before"] = {k: v.clone() for k, v in encoder.state_dict().items()}
        state["reads_left"] = 1  # the critic's read of (s, pi(s)), the only read between the two optimisers

    def read(source, compute, graph):
        if state.get("reads_left") and not graph:
            state["reads_left"] = 0
            now = {k: v.clone() for k, v in encoder.state_dict().items()}
            encoder.load_state_dict(state["before"])
            try:
                with torch.no_grad():
                    return compute()
            finally:
                encoder.load_state_dict(now)
        return compute()

    encoder.kept = read
    agent.model.policy.critic.optimizer.register_step_pre_hook(snapshot)
    agent.model.policy.actor.optimizer.register_step_pre_hook(lambda *_: state.update(reads_left=0))


def test_a_sac_update_runs_the_encoder_once_and_updates_exactly_as_with_five_window_passes():
    agents = {share: _filled_sac(share, learning_rate=0.05) for share in (True, False)}
    passes: dict[bool, list[int]] = {True: [], False: []}
    _recompute_every_read_with_q_pi_on_the_weights_before_the_step(agents[False])
    for share, agent in agents.items():
        encoder = agent.model.policy.context_encoder
        encoder.net.register_forward_hook(
            lambda module, inputs, out, calls=passes[share]: calls.append(out.shape[:-1].numel()))
        np.random.seed(1)
        torch.manual_seed(1)
        agent.model.train(gradient_steps=3, batch_size=16)
    # One pass over 16 x (4 + 1) shared rows before the critic's step; Q(s, pi(s)) after it reuses it.
    assert passes[True] == [16 * 5] * 3 and passes[False] == [16 * 4] * 15
    shared, windows = (agents[s].model.policy.state_dict() for s in (True, False))
    for key in windows:
        torch.testing.assert_close(shared[key], windows[key], rtol=1e-4, atol=1e-5, msg=key)


def test_the_actor_loss_reads_the_posterior_from_before_the_critics_step_and_nothing_else_does():
    enc, critic, actor, obs, _ = _extractors()
    optimiser = torch.optim.SGD(enc.parameters(), lr=0.5)
    optimiser.register_step_post_hook(enc.stepped)
    _, before_mean, before_var = critic.posterior(obs)
    (before_mean.sum() + before_var.sum()).backward()
    optimiser.step()
    with torch.no_grad():
        fresh_mean, _ = enc(*critic.layout.split(obs)[1:])
    assert not torch.allclose(fresh_mean, before_mean)  # the step moved the posterior
    _, mean, var = critic.posterior(obs, graph=False)  # Q(s, pi(s)): no graph, the same batch
    assert torch.equal(mean, before_mean.detach()) and torch.equal(var, before_var.detach())
    assert not mean.requires_grad
    _, with_graph, _ = critic.posterior(obs, graph=True)  # a read that backpropagates computes anew
    torch.testing.assert_close(with_graph.detach(), fresh_mean)
    optimiser.step()
    other = obs.clone()
    _, other_mean, _ = actor.posterior(other, graph=False)  # another batch: the current weights
    with torch.no_grad():
        torch.testing.assert_close(other_mean, enc(*critic.layout.split(other)[1:])[0])


def test_ppo_policy_and_value_function_share_one_encoder_pass_per_batch_until_the_optimiser_steps():
    method = Pearl(SMALL, spec=fake_spec())
    policy = _agent(PPOAgent, method).model.policy
    obs = torch.as_tensor(method.wrap_env(fake_vec_env("continuous", n_envs=1), training=True).reset()).repeat(4, 1)
    calls: list[int] = []
    policy.context_encoder.net.register_forward_hook(lambda module, inputs, out: calls.append(len(out)))
    values, log_prob, _ = policy.evaluate_actions(obs, torch.zeros(4, 1))
    assert calls == [4]  # the policy's read computed it, the value function's reused it
    (values.sum() + log_prob.sum()).backward()
    assert all(p.grad is not None for p in policy.context_encoder.parameters())  # the value loss got the graph
    policy.optimizer.step()
    with torch.no_grad():
        again, _, _ = policy.evaluate_actions(obs, torch.zeros(4, 1))
    assert calls == [4, 4] and not torch.equal(again, values.detach())  # new weights, a new pass


TASK = SMALL.model_copy(update={"context": "task", "context_groups": 4})


def _trial_sac() -> SACAgent:
    """A PEARL SAC agent with oyster's task contexts whose wrapped ring (32 positions x 2 envs) holds 50 vector
    steps of 8-step trials."""
    method = Pearl(TASK, spec=fake_spec())
    venv = method.wrap_env(fake_vec_env("continuous", n_envs=2), training=True)
    config = small_agent_config(SACAgent, n_envs=2, learning_starts=10_000, buffer_size=64)
    agent = SACAgent(config, venv, seed=0, **method.agent_kwargs(AgentInfo.of(SACAgent)))
    agent.learn(100)
    return agent


def _stored_trials(buffer) -> np.ndarray:
    """Each stored transition's trial, numbered from its states (the fake env's first coordinate is t / 8, so a
    trial starts where it is 0), oldest to newest along each env; (positions, envs)."""
    order = (buffer.pos + np.arange(buffer.buffer_size)) % buffer.buffer_size
    ids = np.zeros((buffer.buffer_size, buffer.n_envs), dtype=np.int64)
    for env in range(buffer.n_envs):
        trial = env * 1000
        for pos in order:
            trial += int(buffer.observations[pos, env, 0] == 0.0 and pos != order[0])
            ids[pos, env] = trial
    return ids


def test_task_contexts_come_from_the_stored_transitions_of_each_groups_trial():
    buffer = _trial_sac().model.replay_buffer
    assert buffer.full  # the ring has wrapped over its oldest trials
    truth = _stored_trials(buffer)
    flat_rows = buffer.transitions.reshape(-1, buffer.transitions.shape[-1])
    flat_truth = truth.reshape(-1)
    np.random.seed(0)
    for _ in range(20):
        batch = buffer.sample(16)
        contexts = task_contexts(batch.observations)
        assert contexts is task_contexts(batch.next_observations)
        assert contexts.rows.shape == (4, SMALL.context_size, buffer.layout.row_dim)
        group = contexts.group.numpy()
        actions = batch.actions.numpy().reshape(-1)
        for g in range(4):
            # every sample of the group is a stored transition of the group's trial ...
            trials = {int(flat_truth[np.flatnonzero(buffer.actions.reshape(-1) == a)[0]]) for a in actions[group == g]}
            assert len(trials) == 1, trials
            # ... and so is every row of its context
            for row in contexts.rows[g].numpy():
                at = np.flatnonzero((flat_rows == row).all(axis=1))
                assert len(at) and {int(flat_truth[a]) for a in at} == trials
        torch.testing.assert_close(contexts.kl_share.sum(), torch.tensor(4.0))


def test_trial_by_trial_sampling_keeps_every_stored_transition_as_likely_as_uniform_sampling():
    buffer = _trial_sac().model.replay_buffer
    flat = buffer.actions.reshape(-1)
    assert len(np.unique(flat)) == len(flat)  # each (random) action identifies its transition
    counts = np.zeros(len(flat))
    np.random.seed(1)
    for _ in range(1000):
        np.add.at(counts, np.searchsorted(np.sort(flat), buffer.sample(32).actions.numpy().reshape(-1)), 1)
    expected = 1000 * 32 / len(flat)
    assert np.abs(counts / expected - 1).max() < 0.25


def test_one_posterior_per_trial_serves_s_and_s_prime_and_the_kl_is_summed_over_the_trials():
    model = _trial_sac().model
    np.random.seed(2)
    batch = model.replay_buffer.sample(16)
    contexts = task_contexts(batch.observations)
    extractor = model.policy.critic.features_extractor
    encoder = model.policy.context_encoder
    with torch.no_grad():
        per_trial = encoder(contexts.rows, contexts.mask)
        for obs in (batch.observations, batch.next_observations):
            _, mean, var = extractor.posterior(obs)
            assert torch.equal(mean, per_trial[0][contexts.group]) and torch.equal(var, per_trial[1][contexts.group])
        torch.testing.assert_close(extractor.kl(batch.observations, mean, var), kl_to_prior(*per_trial).sum())
        _, window_mean, _ = extractor.posterior(batch.observations.clone())  # the trailing windows, as acted on
    assert not torch.allclose(window_mean, mean)


def test_a_sac_update_with_task_contexts_runs_the_encoder_once_over_the_contexts():
    agent = _trial_sac()
    passes: list[int] = []
    agent.model.policy.context_encoder.net.register_forward_hook(
        lambda module, inputs, out: passes.append(out.shape[:-1].numel()))
    agent.model.train(gradient_steps=3, batch_size=16)
    assert passes == [4 * SMALL.context_size] * 3


def test_task_contexts_need_an_off_policy_agent():
    with pytest.raises(ConfigError, match="method.context=task.*--agent sac"):
        resolve(method="pearl", agent="ppo", family="pendulum", overrides=["method.context=task"])
    sac = resolve(method="pearl", agent="sac", family="pendulum", overrides=["method.context=task"])
    assert sac.method.context == "task"


def test_method_contract_with_task_contexts():
    check_method(Pearl, TASK, agent="sac", steps=48)
    with pytest.raises(ConfigError, match="method.context=task"):
        check_method(Pearl, TASK, agent="ppo", steps=48)


def test_the_trial_buffer_survives_a_checkpoint_and_keeps_its_trials(tmp_path):
    agent = _trial_sac()
    agent.model.save_replay_buffer(tmp_path / "buffer.pkl")  # what a checkpoint stores
    saved = agent.model.replay_buffer
    agent.model.load_replay_buffer(tmp_path / "buffer.pkl")
    loaded = agent.model.replay_buffer
    assert loaded is not saved and loaded.added == saved.added
    for seed in (0, 1):
        np.random.seed(seed)
        a = saved.sample(16)
        np.random.seed(seed)
        b = loaded.sample(16)
        assert torch.equal(a.actions, b.actions)
        assert torch.equal(task_contexts(a.observations).rows, task_contexts(b.observations).rows)
    agent.learn(40)  # the open trials go on where they were
    starts = loaded.observations[:, :, 0] == 0.0
    order = (loaded.pos + np.arange(32)) % 32
    for env in range(2):
        ids = loaded.trial_of[order, env]
        assert np.array_equal(np.diff(ids) != 0, starts[order[1:], env])  # a new trial exactly where t is 0
