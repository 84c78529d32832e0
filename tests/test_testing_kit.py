"""The testing kit: each contract check passes the built-in components and catches a broken one."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from metazoo_agents.agent import PPOAgent, SACAgent
from metazoo_classic.sampler import CartPoleSampler, PendulumSampler
from metazoo_emerald.config import EmeraldConfig
from metazoo_emerald.method import Emerald
from metazoo_emerald.networks import EmeraldARM, LSTMEncoder, LSTMEncoderConfig
from metazoo_plain.config import PlainConfig
from metazoo_plain.method import Plain
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper

from metazoo.apps.testing import (
    ContractError,
    FakeTaskEnv,
    FakeTaskSampler,
    check_agent,
    check_arm,
    check_encoder,
    check_method,
    check_task_sampler,
    fake_vec_env,
    make_plugin,
)
from metazoo.interfaces import Encoder, Method, TaskDistribution

pytest_plugins = ["pytester"]

SMALL_EMERALD = EmeraldConfig(offline_steps=200, epochs=1, history_length=8)


# --------------------------------------------------------------------------------------------
# The built-in components pass
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("sampler_cls", [CartPoleSampler, PendulumSampler, FakeTaskSampler])
def test_builtin_families_pass(sampler_cls):
    sampler = check_task_sampler(sampler_cls)
    assert "train" in sampler.task_sets()


def test_builtin_encoder_and_arm_pass():
    assert check_encoder(LSTMEncoder, LSTMEncoderConfig(output_dim=5)).output_dim == 5
    for kind in ("continuous", "discrete"):
        assert check_arm(EmeraldARM, SMALL_EMERALD, action_kind=kind).output_dim == SMALL_EMERALD.latent_dim


@pytest.mark.parametrize("agent_cls", [PPOAgent, SACAgent])
def test_builtin_agents_pass(agent_cls):
    check_agent(agent_cls)


@pytest.mark.parametrize(("method_cls", "config", "agent", "kind"), [
    (Plain, None, "ppo", "discrete"),
    (Plain, None, "sac", "continuous"),
    (Emerald, SMALL_EMERALD, "ppo", "continuous"),
    (Emerald, SMALL_EMERALD, "sac", "continuous"),
])
def test_builtin_methods_pass(method_cls, config, agent, kind):
    method = check_method(method_cls, config, agent=agent, action_kind=kind)
    assert isinstance(method, method_cls)


# --------------------------------------------------------------------------------------------
# Methods
# --------------------------------------------------------------------------------------------


class _Features(VecEnvWrapper):
    """Appends tanh(W s) to the observation."""

    def __init__(self, venv: VecEnv, w: np.ndarray) -> None:
        import gymnasium as gym

        dim = venv.observation_space.shape[0] + w.shape[0]
        super().__init__(venv, observation_space=gym.spaces.Box(-np.inf, np.inf, (dim,), np.float32))
        self.w = w

    def _obs(self, obs):
        return np.concatenate([obs, np.tanh(obs @ self.w.T)], axis=1).astype(np.float32)

    def reset(self):
        return self._obs(self.venv.reset())

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        for i in np.flatnonzero(dones):
            infos[i]["terminal_observation"] = self._obs(infos[i]["terminal_observation"][None])[0]
        return self._obs(obs), rewards, dones, infos


class RandomFeatures(Method):
    """Random features of the state, drawn from the method's seed (the correct version)."""

    name = "random-features"
    config_model = PlainConfig

    def __init__(self, config, *, spec, seed=0):
        super().__init__(config, spec=spec, seed=seed)
        self.w = self.rng().normal(size=(4, spec.obs_dim))

    def rng(self) -> np.random.Generator:
        return np.random.default_rng(self.seed)

    def wrap_env(self, venv, *, training):
        return _Features(venv, self.w)

    def state_dict(self):
        return {"w": torch.as_tensor(self.w)}

    def load_state_dict(self, state):
        self.w = state["w"].numpy()


class FixedSeedFeatures(RandomFeatures):
    """Ignores its seed: the features are the same for every seed."""

    def rng(self):
        return np.random.default_rng(0)


class UnseededFeatures(RandomFeatures):
    """Draws from OS entropy: not reproducible."""

    def rng(self):
        return np.random.default_rng()


class ForgetfulFeatures(RandomFeatures):
    """load_state_dict does not restore the features."""

    def load_state_dict(self, state):
        pass


class WrongSpace(Plain):
    """Declares the raw observation space but returns longer observations."""

    def wrap_env(self, venv, *, training):
        w = np.zeros((2, self.spec.obs_dim))
        wrapped = _Features(venv, w)
        wrapped.observation_space = venv.observation_space
        return wrapped


class RawTerminal(RandomFeatures):
    """Forgets to rewrite the terminal observation."""

    def wrap_env(self, venv, *, training):
        wrapper = super().wrap_env(venv, training=training)
        wrapper.step_wait = lambda: (lambda o, r, d, i: (wrapper._obs(o), r, d, i))(*venv.step_wait())
        return wrapper


class OverBudget(Plain):
    """Claims more offline transitions than it was given."""

    def pretrain(self, ctx):
        return ctx.budget + 1


def test_random_features_with_its_seed_passes():
    check_method(RandomFeatures, agent="ppo")


@pytest.mark.parametrize(("method_cls", "message"), [
    (FixedSeedFeatures, "methods built with seeds 0 and 1 are identical.*ignores its seed"),
    (UnseededFeatures, "two methods built and pretrained with seed 0 differ.*unseeded"),
    (ForgetfulFeatures, "a method given load_state_dict.*behaves differently"),
    (WrongSpace, r"wrap_env.training=False. gives observations of shape \(5,\).*observation_space has shape \(3,\)"),
    (RawTerminal, r"wrap_env.training=False. leaves info\['terminal_observation'\] of shape \(3,\)"),
    (OverBudget, "pretrain\\(\\) returned 257 with a budget of 256"),
])
def test_check_method_catches(method_cls, message):
    with pytest.raises(ContractError, match=rf"check_method\({method_cls.__name__}\): {message}"):
        check_method(method_cls, agent=None)


# --------------------------------------------------------------------------------------------
# Encoders and ARMs
# --------------------------------------------------------------------------------------------


class WrongSize(Encoder):
    """Declares 4 outputs, returns 3."""

    name = "wrong-size"

    def __init__(self, config, *, input_dim):
        super().__init__(config, input_dim=input_dim)
        self.net = torch.nn.Linear(input_dim, 3)

    @property
    def output_dim(self):
        return 4

    def forward(self, window, mask):
        return self.net(window).sum(dim=1)


class ReadsPadding(WrongSize):
    """Sums every row, padded ones included."""

    @property
    def output_dim(self):
        return 3


class Detached(ReadsPadding):
    """Masks properly but cuts the gradient."""

    def forward(self, window, mask):
        with torch.no_grad():
            return (self.net(window) * mask[:, :, None]).sum(dim=1)


def test_check_encoder_catches_a_size_that_disagrees_with_output_dim():
    with pytest.raises(ContractError, match=r"check_encoder\(WrongSize\): forward returned z of shape \(5, 3\).*"
                       r"output_dim declares 4; make forward return"):
        check_encoder(WrongSize)


@pytest.mark.parametrize(("encoder_cls", "message"), [
    (ReadsPadding, "z changes when rows where mask == 0 change; ignore padded rows"),
    (Detached, "no parameter gets a gradient"),
])
def test_check_encoder_catches(encoder_cls, message):
    with pytest.raises(ContractError, match=message):
        check_encoder(encoder_cls)


class NaNARM(EmeraldARM):
    """A regulariser that is NaN."""

    def losses(self, batch):
        out = super().losses(batch)
        out["regulariser"] = out["regulariser"] * float("nan")
        return out


class NoTotal(EmeraldARM):
    def losses(self, batch):
        out = super().losses(batch)
        del out["total"]
        return out


@pytest.mark.parametrize(("arm_cls", "message"), [
    (NaNARM, "loss 'regulariser' is not a finite scalar"),
    (NoTotal, "with the key 'total'"),
])
def test_check_arm_catches(arm_cls, message):
    with pytest.raises(ContractError, match=message):
        check_arm(arm_cls, SMALL_EMERALD)


# --------------------------------------------------------------------------------------------
# Task samplers
# --------------------------------------------------------------------------------------------


class Leaky(FakeTaskSampler):
    """A test set that holds a training task."""

    def task_sets(self):
        sets = dict(super().task_sets())
        sets["moderate"] = (TaskDistribution.product("leak", self.name, target=(0.5, 0.75)),)
        return sets


class _Inert(FakeTaskEnv):
    def set_task(self, task):
        self.task = task  # the target is never applied


class Inert(FakeTaskSampler):
    def make_env(self, action_kind):
        return _Inert(action_kind, self.horizon)


class NoTrain(FakeTaskSampler):
    def task_sets(self):
        sets = dict(super().task_sets())
        sets["training"] = sets.pop("train")
        return sets


class Unseeded(FakeTaskSampler):
    def task_sets(self):
        sets = dict(super().task_sets())
        target = float(np.random.default_rng().uniform(2, 3))
        sets["extreme"] = (TaskDistribution.product("far", self.name, target=(target,)),)
        return sets


def test_check_task_sampler_catches_test_sets_that_overlap_training():
    with pytest.raises(ContractError, match=r"check_task_sampler\(Leaky\): test set 'moderate' shares 1 task\(s\) "
                       r"with the training set, e.g. fake\[target=0.5\]; test tasks must be unseen"):
        check_task_sampler(Leaky)


@pytest.mark.parametrize(("sampler_cls", "message"), [
    (Inert, "set_task\\(\\) does not change the env"),
    (NoTrain, "has no 'train' set"),
    (Unseeded, "differs between two samplers built with the same seed"),
])
def test_check_task_sampler_catches(sampler_cls, message):
    with pytest.raises(ContractError, match=message):
        check_task_sampler(sampler_cls)


# --------------------------------------------------------------------------------------------
# Agents
# --------------------------------------------------------------------------------------------


class CannotLoad(PPOAgent):
    """save() writes the model, load() does nothing."""

    def load(self, path):
        pass


class CountOnly(PPOAgent):
    """save / load keep the step counter but not the weights."""

    def save(self, path):
        with open(f"{path}/steps.txt", "w") as fh:
            fh.write(str(self.num_timesteps))

    def load(self, path):
        with open(f"{path}/steps.txt") as fh:
            self.model.num_timesteps = int(fh.read())


class Lazy(PPOAgent):
    """Learns only a quarter of what it is asked."""

    def learn(self, steps, callbacks=()):
        super().learn(steps // 4, callbacks)


class Overshooting(PPOAgent):
    """Learns twice what it is asked, past the budget."""

    def learn(self, steps, callbacks=()):
        super().learn(2 * steps, callbacks)


@pytest.mark.parametrize(("agent_cls", "message"), [
    (CannotLoad, "after load\\(\\), num_timesteps is 0, not the saved 64"),
    (CountOnly, "after load\\(\\), predict\\(\\) differs from the saved agent's; save\\(\\) must write the weights"),
    (Lazy, "num_timesteps is 16 after learn\\(64\\)"),
    (Overshooting, "num_timesteps is 128 after learn\\(64\\)"),
])
def test_check_agent_catches(agent_cls, message):
    with pytest.raises(ContractError, match=rf"check_agent\({agent_cls.__name__}\): {message}"):
        check_agent(agent_cls, action_kind="discrete")


# --------------------------------------------------------------------------------------------
# Fakes, make_plugin and the pytest plugin
# --------------------------------------------------------------------------------------------


def test_fake_env_rewards_acting_on_the_target():
    env = FakeTaskEnv("continuous", horizon=3)
    env.set_task(FakeTaskSampler().task_sets()["train"][0].tasks[-1])  # target 0.5
    env.reset(seed=0)
    _, good, *_ = env.step(np.array([0.5]))
    _, bad, *_ = env.step(np.array([-1.0]))
    obs, _, _, truncated, _ = env.step(np.array([0.0]))
    assert good == 0.0 and bad == pytest.approx(-2.25) and truncated
    assert obs.tolist() == pytest.approx([1.0, 0.0, -0.25])
    assert fake_vec_env("discrete", n_envs=3).num_envs == 3


def test_make_plugin_rejects_an_unknown_kind():
    with pytest.raises(TypeError, match="unknown kind 'method'"):
        make_plugin(method=[Plain])


def test_the_pytest_plugin_registers_for_one_test_only(pytester, monkeypatch):
    monkeypatch.setenv("PYTEST_DISABLE_PLUGIN_AUTOLOAD", "1")
    pytester.makepyfile(test_inner="""
        from metazoo import plugins
        from metazoo.apps.testing import FakeTaskSampler
        from metazoo_plain.method import Plain

        class Mine(Plain):
            name = "mine"

        def test_registered(metazoo_plugin, metazoo_cli, fake_sampler, tmp_path):
            registry = metazoo_plugin(methods=[Mine], task_samplers=[FakeTaskSampler], name="kit-test")
            assert registry.provenance("method", "mine")["plugin"] == "kit-test"
            code, out, err = metazoo_cli("train", "--method", "mine", "--agent", "ppo", "--family", "fake",
                                         "--quiet", "--run-dir", str(tmp_path / "run"),
                                         "--set", "experiment.total_steps=64", "--set", "experiment.eval_episodes=1",
                                         "--set", "agent.n_envs=1", "--set", "agent.n_steps=32",
                                         "--set", "agent.batch_size=32")
            assert code == 0, err
            assert fake_sampler.horizon == 8

        def test_gone_afterwards():
            assert "mine" not in plugins.registry().names("method")
    """)
    result = pytester.runpytest("-p", "metazoo.apps.pytest_plugin", "-p", "no:cacheprovider", "-q")
    result.assert_outcomes(passed=2)
