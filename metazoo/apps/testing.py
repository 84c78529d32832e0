"""The plugin author's testing kit: fakes, contract checks and a plugin builder.

Contract checks build a component the way metazoo does, exercise its protocol on tiny fake envs,
and raise ``ContractError`` (an AssertionError, so pytest shows it plainly) whose message names
the component, what is wrong and what to fix::

    from metazoo.apps.testing import check_encoder, check_method, check_task_sampler

    def test_my_plugin():
        check_task_sampler(MyFamily)
        check_encoder(MyEncoder)
        check_method(MyMethod, MyMethod.config_model(offline_steps=200))   # small budgets

Fakes: ``FakeTaskSampler`` (family ``fake``: a repeated bandit whose best action is the task's
``target``; discrete or continuous actions, 8 steps), ``FakeTaskEnv``, ``fake_spec``,
``fake_vec_env`` and ``fake_dataset``. ``make_plugin`` turns component classes into a plugin object
for ``metazoo.plugins.register_plugin`` (the pytest fixture ``metazoo_plugin`` does it for one test).
"""

from __future__ import annotations

import io
import tempfile
import types
from collections.abc import Callable, Iterable, Sequence
from typing import Any, NoReturn

import gymnasium as gym
import numpy as np
import torch
from pydantic import Field

from metazoo.config import ComponentConfig
from metazoo.datasets import TransitionDataset, collect_random
from metazoo.envs import make_vec_env, spec_of
from metazoo.hookspecs import hookimpl
from metazoo.interfaces import (
    ARM,
    ActionKind,
    Agent,
    AgentInfo,
    Component,
    Encoder,
    EnvSpec,
    Method,
    PretrainContext,
    Task,
    TaskDistribution,
    TaskEnv,
    TaskSampler,
    TaskSets,
)

ACTION_KINDS = ("discrete", "continuous")


class ContractError(AssertionError):
    """A component breaks the contract of its base class; the message says what to fix."""


def _fail(check: str, component: Any, problem: str, fix: str) -> NoReturn:
    name = component.__name__ if isinstance(component, type) else type(component).__name__
    raise ContractError(f"{check}({name}): {problem}; {fix}")


# --------------------------------------------------------------------------------------------
# Fakes
# --------------------------------------------------------------------------------------------


class FakeConfig(ComponentConfig):
    """The fake family's settings."""

    horizon: int = Field(8, gt=1, description="Steps per episode.")


class FakeTaskEnv(TaskEnv):
    """A repeated bandit: reward for acting close to the task's ``target``, which the policy must infer.

    Observation ``[t / horizon, previous action, previous reward]``. Continuous action a in [-1, 1],
    reward ``-(a - target)^2``; discrete actions {0, 1}, reward 1 for action ``target > 0``.
    """

    def __init__(self, action_kind: ActionKind = "continuous", horizon: int = 8) -> None:
        self.action_kind = action_kind
        self.horizon = horizon
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, shape=(3,), dtype=np.float32)
        if action_kind == "discrete":
            self.action_space = gym.spaces.Discrete(2)
        else:
            self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        self.target = 0.0
        self.t = 0
        self.last = np.zeros(2, dtype=np.float32)

    def set_task(self, task: Task) -> None:
        self.target = float(task.values["target"])
        self.task = task

    def _obs(self) -> np.ndarray:
        return np.array([self.t / self.horizon, *self.last], dtype=np.float32)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self.t = 0
        self.last = np.zeros(2, dtype=np.float32)
        return self._obs(), {}

    def step(self, action):
        if self.action_kind == "discrete":
            a = float(int(action))
            reward = float(a == float(self.target > 0))
        else:
            a = float(np.clip(np.asarray(action, dtype=np.float64).reshape(-1)[0], -1.0, 1.0))
            reward = -((a - self.target) ** 2)
        self.t += 1
        self.last = np.array([a, reward], dtype=np.float32)
        return self._obs(), reward, False, self.t >= self.horizon, {}


class FakeTaskSampler(TaskSampler):
    """A tiny fake family for tests: targets +-0.25/0.5 to train, +-0.75 moderate, +-1 extreme."""

    name = "fake"
    config_model = FakeConfig
    action_kinds = ACTION_KINDS
    TRAIN = (-0.5, -0.25, 0.25, 0.5)
    config: FakeConfig

    def __init__(self, config: FakeConfig | None = None, *, seed: int = 0) -> None:
        super().__init__(config or FakeConfig(), seed=seed)

    @property
    def horizon(self) -> int:
        return self.config.horizon

    def task_sets(self) -> TaskSets:
        return {
            "train": (TaskDistribution.product("train", self.name, target=self.TRAIN),),
            "moderate": (TaskDistribution.product("target=-0.75/0.75", self.name, target=(-0.75, 0.75)),),
            "extreme": (TaskDistribution.product("target=-1/1", self.name, target=(-1.0, 1.0)),),
        }

    def make_env(self, action_kind: ActionKind) -> TaskEnv:
        return FakeTaskEnv(action_kind, self.horizon)


def fake_spec(action_kind: ActionKind = "continuous") -> EnvSpec:
    """The EnvSpec of the fake family."""
    return spec_of(FakeTaskSampler(), action_kind)


def fake_vec_env(action_kind: ActionKind = "continuous", *, n_envs: int = 2, seed: int = 0,
                 episodes_per_trial: int = 1):
    """A vector env of fake multi-task envs over the training tasks, as the trainer builds it."""
    sampler = FakeTaskSampler()
    return make_vec_env(sampler, sampler.task_sets()["train"], n_envs=n_envs, action_kind=action_kind,
                        episodes_per_trial=episodes_per_trial, seed=seed)


def fake_dataset(action_kind: ActionKind = "continuous", steps: int = 64, seed: int = 0) -> TransitionDataset:
    """Random-policy transitions on the fake training tasks (what an ARM trains on)."""
    sampler = FakeTaskSampler()
    tasks = [t for d in sampler.task_sets()["train"] for t in d.tasks]
    return collect_random(sampler, tasks, steps, fake_spec(action_kind), seed=seed)


HOOK_OF_KIND = {
    "task_samplers": "register_task_samplers",
    "encoders": "register_encoders",
    "arms": "register_arms",
    "agents": "register_agents",
    "methods": "register_methods",
    "commands": "register_commands",
}


def make_plugin(**components: Iterable[Any]) -> types.SimpleNamespace:
    """A plugin object registering the given components: ``make_plugin(methods=[Mine], task_samplers=[F])``.

    Pass it to ``metazoo.plugins.register_plugin(obj, name)`` (or the ``metazoo_plugin`` fixture).
    """
    unknown = sorted(set(components) - set(HOOK_OF_KIND))
    if unknown:
        raise TypeError(f"make_plugin: unknown kind {unknown[0]!r}; use one of {', '.join(HOOK_OF_KIND)}")
    hooks: dict[str, Callable[..., None]] = {}
    for kind, objs in components.items():
        objs = list(objs)

        def hook(register, _objs=objs) -> None:
            for obj in _objs:
                register(obj)

        hooks[HOOK_OF_KIND[kind]] = hookimpl(hook)
    return types.SimpleNamespace(**hooks)


# --------------------------------------------------------------------------------------------
# Helpers of the checks
# --------------------------------------------------------------------------------------------

#: Settings that make any SB3-style agent config tiny, applied where the config has the field.
SMALL_AGENT = {"n_envs": 1, "n_steps": 32, "batch_size": 16, "n_epochs": 1, "learning_starts": 0,
               "buffer_size": 2000, "net_arch": [16]}


def small_agent_config(agent_cls: type[Agent], **overrides: Any) -> ComponentConfig:
    """``agent_cls``'s config with tiny rollouts, batches and networks (for tests only)."""
    fields = agent_cls.config_model.model_fields
    values = {k: v for k, v in {**SMALL_AGENT, **overrides}.items() if k in fields}
    return agent_cls.config_model.model_validate(values)


def _config(cls: type[Component], config: ComponentConfig | None, check: str) -> ComponentConfig:
    if config is not None:
        return config
    try:
        return cls.config_model()
    except Exception as exc:
        _fail(check, cls, f"its config_model {cls.config_model.__name__} has required fields ({exc})",
              "pass a config, or give every field a default")


def _arrays(state: Any) -> list[np.ndarray]:
    """Every tensor / array in a nested state dict, flattened in a stable order."""
    if isinstance(state, torch.Tensor):
        return [state.detach().cpu().double().numpy().ravel()] if state.is_floating_point() else []
    if isinstance(state, np.ndarray):
        return [state.astype(np.float64).ravel()] if np.issubdtype(state.dtype, np.floating) else []
    if isinstance(state, dict):
        return [a for k in sorted(state, key=str) for a in _arrays(state[k])]
    if isinstance(state, list | tuple):
        return [a for v in state for a in _arrays(v)]
    return []


def _same(a: Sequence[np.ndarray], b: Sequence[np.ndarray]) -> bool:
    if len(a) != len(b):
        return False
    return all(x.shape == y.shape and np.allclose(x, y, atol=1e-6) for x, y in zip(a, b, strict=True))


def _grad_flows(module: torch.nn.Module) -> bool:
    return any(p.grad is not None and bool(p.grad.abs().sum() > 0) for p in module.parameters())


# --------------------------------------------------------------------------------------------
# check_task_sampler
# --------------------------------------------------------------------------------------------


def check_task_sampler(sampler_cls: type[TaskSampler], config: ComponentConfig | None = None, *,
                       seed: int = 0) -> TaskSampler:
    """Task sets (named, non-empty, reproducible, test sets disjoint from training) and envs."""
    c = "check_task_sampler"
    config = _config(sampler_cls, config, c)
    sampler = sampler_cls(config, seed=seed)
    if not isinstance(sampler.horizon, int) or sampler.horizon <= 0:
        _fail(c, sampler_cls, f"horizon is {sampler.horizon!r}", "return the steps per episode, a positive int")
    kinds = tuple(sampler_cls.action_kinds)
    if not kinds or set(kinds) - set(ACTION_KINDS):
        _fail(c, sampler_cls, f"action_kinds is {kinds!r}", "list 'discrete' and/or 'continuous'")
    if sampler_cls.metric not in ("return", "success"):
        _fail(c, sampler_cls, f"metric is {sampler_cls.metric!r}", "use 'return' or 'success'")
    sets = sampler.task_sets()
    _check_sets(sampler_cls, sets)
    again = sampler_cls(config, seed=seed).task_sets()
    if _dump(again) != _dump(sets):
        _fail(c, sampler_cls, "task_sets() differs between two samplers built with the same seed",
              "draw any random task parameters from self.seed, not from an unseeded generator")
    if not isinstance(sampler.version(), str):
        _fail(c, sampler_cls, "version() does not return a str", "return a string that changes with the task sets")
    for kind in kinds:
        _check_family_env(sampler_cls, sampler, kind, sets)
    return sampler


def _dump(sets: TaskSets) -> dict[str, list]:
    return {k: [d.model_dump() for d in v] for k, v in sets.items()}


def _check_sets(sampler_cls: type[TaskSampler], sets: TaskSets) -> None:
    c = "check_task_sampler"
    if "train" not in sets:
        _fail(c, sampler_cls, f"task_sets() has no 'train' set (it has {sorted(sets)})",
              "name the training set 'train'")
    for regime, dists in sets.items():
        if not dists or not all(isinstance(d, TaskDistribution) and len(d) > 0 for d in dists):
            _fail(c, sampler_cls, f"task set {regime!r} is empty or holds something other than TaskDistributions",
                  "give every regime a tuple of non-empty TaskDistribution objects")
        for d in dists:
            wrong = [t for t in d.tasks if t.family != sampler_cls.name]
            if wrong:
                _fail(c, sampler_cls, f"task {wrong[0]} in {regime!r} has family {wrong[0].family!r}",
                      f"build tasks with family={sampler_cls.name!r} (the sampler's name)")
    train = {t for d in sets["train"] for t in d.tasks}
    for regime, dists in sets.items():
        if regime == "train":
            continue
        shared = sorted({t for d in dists for t in d.tasks} & train, key=str)
        if shared:
            _fail(c, sampler_cls, f"test set {regime!r} shares {len(shared)} task(s) with the training set, "
                  f"e.g. {shared[0]}", "test tasks must be unseen: remove them from the test or the training set")


def _rollout(env: gym.Env, task: Task, steps: int) -> np.ndarray:
    """Observations and rewards of a fixed action sequence on ``task``."""
    env.unwrapped.set_task(task)
    obs, _ = env.reset(seed=0)
    env.action_space.seed(0)
    out = [np.asarray(obs, dtype=np.float64).ravel()]
    for _ in range(steps):
        obs, reward, terminated, truncated, _ = env.step(env.action_space.sample())
        out.append(np.append(np.asarray(obs, dtype=np.float64).ravel(), float(reward)))
        if terminated or truncated:
            obs, _ = env.reset(seed=1)
    return np.concatenate(out)


def _check_family_env(sampler_cls: type[TaskSampler], sampler: TaskSampler, kind: ActionKind,
                      sets: TaskSets) -> None:
    c = "check_task_sampler"
    env = sampler.make_env(kind)
    if not isinstance(env, TaskEnv):
        _fail(c, sampler_cls, f"make_env({kind!r}) returned a {type(env).__name__}",
              "return a metazoo.TaskEnv (a gymnasium.Env with set_task)")
    space = env.action_space
    expected = gym.spaces.Discrete if kind == "discrete" else gym.spaces.Box
    if not isinstance(space, expected):
        _fail(c, sampler_cls, f"make_env({kind!r}) has a {type(space).__name__} action space",
              f"give {kind} envs a {expected.__name__} action space, or drop {kind!r} from action_kinds")
    task = sets["train"][0].tasks[0]
    env.set_task(task)
    obs, _ = env.reset(seed=0)
    if env.unwrapped.task != task:
        _fail(c, sampler_cls, "after set_task(task), env.task is not that task", "store it: self.task = task")
    shape = env.observation_space.shape
    if np.asarray(obs).shape != shape or not np.isfinite(obs).all():
        _fail(c, sampler_cls, f"reset() returned an observation of shape {np.asarray(obs).shape} (or not finite), "
              f"but observation_space has shape {shape}", "return observations that match observation_space")
    steps = min(sampler.horizon, 50)
    wrapped = gym.wrappers.TimeLimit(env, max_episode_steps=sampler.horizon)
    base = _rollout(wrapped, task, steps)
    if not np.isfinite(base).all():
        _fail(c, sampler_cls, f"a random rollout on {task} gave NaN or infinite observations or rewards",
              "keep the dynamics finite for every task")
    others = [d.tasks[-1] for regime, dists in sets.items() for d in dists if regime != "train"]
    others.append(sets["train"][-1].tasks[-1])
    if all(t == task or np.allclose(_rollout(wrapped, t, steps), base) for t in others):
        _fail(c, sampler_cls, f"set_task() does not change the env: the same actions give the same "
              f"observations and rewards on {task} and on {others[0]}",
              "apply the task's parameters to the dynamics or the reward in set_task")
    env.close()


# --------------------------------------------------------------------------------------------
# check_encoder / check_arm
# --------------------------------------------------------------------------------------------


def _window(batch: int, length: int, dim: int, gen: torch.Generator) -> tuple[torch.Tensor, torch.Tensor]:
    """Windows as metazoo builds them: valid rows first, zeros after; row 0 has an empty history."""
    counts = torch.linspace(0, length, batch).round().long()
    mask = (torch.arange(length)[None, :] < counts[:, None]).float()
    return torch.randn(batch, length, dim, generator=gen) * mask[:, :, None], mask


def check_encoder(encoder_cls: type[Encoder], config: ComponentConfig | None = None, *, input_dim: int = 7,
                  length: int = 6, batch: int = 5) -> Encoder:
    """z has the declared size, is finite (empty histories too), ignores padded rows and gets gradients."""
    c = "check_encoder"
    config = _config(encoder_cls, config, c)
    enc = encoder_cls(config, input_dim=input_dim)
    dim = enc.output_dim
    if not isinstance(dim, int) or dim <= 0:
        _fail(c, encoder_cls, f"output_dim is {dim!r}", "return the size of z, a positive int")
    gen = torch.Generator().manual_seed(0)
    window, mask = _window(batch, length, input_dim, gen)
    z = enc(window, mask)
    if not isinstance(z, torch.Tensor) or tuple(z.shape) != (batch, dim):
        shape = tuple(z.shape) if isinstance(z, torch.Tensor) else type(z).__name__
        _fail(c, encoder_cls, f"forward returned z of shape {shape} for a batch of {batch}, but output_dim "
              f"declares {dim}", "make forward return (batch, output_dim), or output_dim the size forward gives")
    if not torch.isfinite(z).all():
        _fail(c, encoder_cls, "z has NaN or infinite values (row 0 has an empty history: mask all zeros)",
              "handle empty histories, e.g. as a single zero row")
    # Padded rows are zeros in metazoo's windows, but a non-empty window's z must not depend on them
    # (an encoder reading them gives a z that changes with the window length H).
    padding = (1 - mask) * (mask.sum(dim=1, keepdim=True) > 0)
    noisy = window + torch.randn(window.shape, generator=gen) * padding[:, :, None]
    if not torch.allclose(enc(noisy, mask), z, atol=1e-5):
        _fail(c, encoder_cls, "z changes when rows where mask == 0 change", "ignore padded rows: use the mask")
    single = enc(window[-1:], mask[-1:])
    if not torch.allclose(single[0], z[-1], atol=1e-5):
        _fail(c, encoder_cls, "z of a window depends on the other windows of the batch",
              "encode each window on its own (no batch statistics in forward)")
    params = list(enc.parameters())
    if params:
        if z.requires_grad:
            z.pow(2).sum().backward()
        if not z.requires_grad or not _grad_flows(enc):
            _fail(c, encoder_cls, "no parameter gets a gradient from z", "compute z from the parameters, "
                  "without .detach() or torch.no_grad()")
    return enc


def check_arm(arm_cls: type[ARM], config: ComponentConfig | None = None, *, action_kind: ActionKind = "continuous",
              length: int = 8, batch: int = 16) -> ARM:
    """losses() holds a finite scalar "total" that trains the ARM; represent() has the declared size."""
    c = "check_arm"
    config = _config(arm_cls, config, c)
    spec = fake_spec(action_kind)
    arm = arm_cls(config, spec=spec)
    dim = arm.output_dim
    if not isinstance(dim, int) or dim <= 0:
        _fail(c, arm_cls, f"output_dim is {dim!r}", "return the size of the representation, a positive int")
    data = fake_dataset(action_kind, steps=4 * batch)
    b = data.batch(np.arange(batch), length)
    losses = arm.losses(b)
    if not isinstance(losses, dict) or "total" not in losses:
        _fail(c, arm_cls, "losses() did not return a dict with the key 'total'", "return {'total': ..., ...}")
    for key, value in losses.items():
        if not isinstance(value, torch.Tensor) or value.numel() != 1 or not torch.isfinite(value).all():
            _fail(c, arm_cls, f"loss {key!r} is not a finite scalar tensor ({value!r})",
                  "return one finite scalar tensor per loss term")
    if losses["total"].requires_grad:
        losses["total"].backward()
    if not losses["total"].requires_grad or not _grad_flows(arm):
        _fail(c, arm_cls, "losses()['total'].backward() gives no parameter a gradient",
              "compute the total loss from the ARM's parameters")
    with torch.no_grad():
        x = arm.represent(b["obs"], b["window"], b["mask"])
    if tuple(x.shape) != (batch, dim) or not torch.isfinite(x).all():
        _fail(c, arm_cls, f"represent() returned shape {tuple(x.shape)} (or non-finite values), but output_dim "
              f"declares {dim}", "make represent return (batch, output_dim) finite values")
    return arm


# --------------------------------------------------------------------------------------------
# check_agent
# --------------------------------------------------------------------------------------------


def _predictions(agent: Agent, venv, n: int = 8) -> np.ndarray:
    obs = venv.reset()
    out = []
    for _ in range(n):
        actions, _ = agent.predict(obs, deterministic=True)
        out.append(np.asarray(actions, dtype=np.float64).ravel())
        obs, _, _, _ = venv.step(actions)
    return np.concatenate(out)


def check_agent(agent_cls: type[Agent], config: ComponentConfig | None = None, *,
                action_kind: ActionKind | None = None, steps: int = 64) -> None:
    """learn counts its steps, predict gives valid actions, and save / load restores the agent."""
    c = "check_agent"
    if not isinstance(agent_cls.on_policy, bool):
        _fail(c, agent_cls, f"on_policy is {agent_cls.on_policy!r}", "set on_policy = True or False")
    kinds = (action_kind,) if action_kind else tuple(agent_cls.action_kinds)
    if not kinds or set(kinds) - set(ACTION_KINDS):
        _fail(c, agent_cls, f"action_kinds is {kinds!r}", "list 'discrete' and/or 'continuous'")
    config = config or small_agent_config(agent_cls)
    n_envs = int(getattr(config, "n_envs", 1))
    for kind in kinds:
        agent = agent_cls(config, fake_vec_env(kind, n_envs=n_envs), seed=0)
        agent.learn(steps)
        if not steps - steps % n_envs <= agent.num_timesteps <= steps:
            _fail(c, agent_cls, f"num_timesteps is {agent.num_timesteps} after learn({steps}) ({kind} actions)",
                  f"learn must run the steps it is asked for, rounded down to a multiple of n_envs={n_envs}, "
                  "never more (every method gets the same budget), and count them in num_timesteps")
        probe = fake_vec_env(kind, n_envs=n_envs, seed=7)
        actions, _ = agent.predict(probe.reset(), deterministic=True)
        space = probe.action_space
        if len(actions) != n_envs or not all(space.contains(np.asarray(a, dtype=space.dtype)) for a in actions):
            _fail(c, agent_cls, f"predict() returned {actions!r}, not one valid action per env of {space}",
                  "return a batch of actions from the env's action space")
        expected = _predictions(agent, fake_vec_env(kind, n_envs=n_envs, seed=7))
        with tempfile.TemporaryDirectory() as tmp:
            agent.save(tmp)
            other = agent_cls(config, fake_vec_env(kind, n_envs=n_envs), seed=1)
            other.load(tmp)
        if other.num_timesteps != agent.num_timesteps:
            _fail(c, agent_cls, f"after load(), num_timesteps is {other.num_timesteps}, not the saved "
                  f"{agent.num_timesteps}", "save and restore the step counter")
        if not np.allclose(_predictions(other, fake_vec_env(kind, n_envs=n_envs, seed=7)), expected, atol=1e-5):
            _fail(c, agent_cls, "after load(), predict() differs from the saved agent's",
                  "save() must write the weights and load() restore them in place, onto the same object")
        other.learn(steps)
        if other.num_timesteps < agent.num_timesteps + steps:
            _fail(c, agent_cls, f"a loaded agent at {agent.num_timesteps} steps is at {other.num_timesteps} after "
                  f"learn({steps})", "learn must continue from num_timesteps, not start again")


# --------------------------------------------------------------------------------------------
# check_method
# --------------------------------------------------------------------------------------------


def _probe(method: Method, kind: ActionKind, *, training: bool, horizon: int) -> np.ndarray:
    """The observations ``method``'s pipeline gives for a fixed env seed and action sequence."""
    c = "check_method"
    base = fake_vec_env(kind, n_envs=2, seed=123, episodes_per_trial=method.episodes_per_trial)
    venv = method.wrap_env(base, training=training)
    if venv is None or not hasattr(venv, "step_wait") or venv.num_envs != base.num_envs:
        _fail(c, type(method), f"wrap_env(training={training}) did not return a VecEnv of {base.num_envs} envs",
              "return the given VecEnv, or a VecEnvWrapper around it")
    shape = venv.observation_space.shape
    rng = np.random.default_rng(5)
    obs = venv.reset()
    if np.asarray(obs).shape[1:] != shape:
        _fail(c, type(method), f"wrap_env(training={training}) gives observations of shape "
              f"{np.asarray(obs).shape[1:]}, but its observation_space has shape {shape}",
              "set observation_space to what the wrapper returns")
    out = [np.asarray(obs, dtype=np.float64)]
    for _ in range(2 * horizon * method.episodes_per_trial + 1):
        actions = rng.integers(2, size=2) if kind == "discrete" else rng.uniform(-1, 1, (2, 1)).astype(np.float32)
        obs, _, dones, infos = venv.step(actions)
        out.append(np.asarray(obs, dtype=np.float64))
        for i in np.flatnonzero(dones):
            final = np.asarray(infos[i].get("terminal_observation", obs[i]))
            if final.shape != shape:
                _fail(c, type(method), f"wrap_env(training={training}) leaves info['terminal_observation'] of "
                      f"shape {final.shape}, but its observations have shape {shape}",
                      "rewrite the terminal observation like the others (SB3 bootstraps values from it)")
    every = np.stack(out)
    if every.shape[2:] != shape or not np.isfinite(every).all():
        _fail(c, type(method), f"wrap_env(training={training}) gives observations of shape {every.shape[2:]} "
              f"(or non-finite values) after a few steps, but its observation_space has shape {shape}",
              "return finite observations of the declared shape at every step")
    return every


def _agent_class(agent: str | type[Agent] | None) -> type[Agent] | None:
    if agent is None or isinstance(agent, type):
        return agent
    from metazoo.plugins import registry

    return registry().get("agent", agent)


def check_method(method_cls: type[Method], config: ComponentConfig | None = None, *,
                 agent: str | type[Agent] | None = "ppo", agent_config: ComponentConfig | None = None,
                 action_kind: ActionKind = "continuous", budget: int = 256, steps: int = 64) -> Method:
    """Pretraining within budget, a consistent pipeline, seeding, state round trips, and a short learn.

    Pass a config with small budgets (EMERALD: ``EmeraldConfig(offline_steps=200, epochs=1)``).
    ``agent`` (a registered name or class, None to skip) learns ``steps`` steps with the method.
    """
    c = "check_method"
    from metazoo.train import seed_everything

    config = _config(method_cls, config, c)
    sampler = FakeTaskSampler()
    spec = fake_spec(action_kind)
    train = sampler.task_sets()["train"]

    def build(seed: int) -> tuple[Method, list[np.ndarray]]:
        seed_everything(seed, 1)
        method = method_cls(config, spec=spec, seed=seed)
        used = method.pretrain(PretrainContext(sampler, train, budget, seed, log=lambda record: None))
        if not isinstance(used, int | np.integer) or not 0 <= used <= budget:
            _fail(c, method_cls, f"pretrain() returned {used!r} with a budget of {budget}",
                  "return the env transitions pretraining consumed, an int between 0 and ctx.budget")
        return method, fingerprint(method)

    def fingerprint(method: Method) -> list[np.ndarray]:
        return [*_arrays(method.state_dict()), _probe(method, action_kind, training=False, horizon=sampler.horizon)]

    method, first = build(0)
    _probe(method, action_kind, training=True, horizon=sampler.horizon)
    _, again = build(0)
    if not _same(first, again):
        _fail(c, method_cls, "two methods built and pretrained with seed 0 differ", "draw every random number "
              "from `seed` (or the global RNGs metazoo seeds), never from an unseeded generator")
    _, other = build(1)
    if _arrays(method.state_dict()) and _same(first, other):
        _fail(c, method_cls, "methods built with seeds 0 and 1 are identical although the method has learned state",
              "the method ignores its seed (a fixed seed somewhere?): draw random numbers from `seed`")
    _check_state_round_trip(method_cls, config, spec, method, first)
    _check_agent_side(method_cls, method, _agent_class(agent), agent_config, action_kind, steps)
    return method


def _check_state_round_trip(method_cls: type[Method], config: ComponentConfig, spec: EnvSpec, method: Method,
                            expected: list[np.ndarray]) -> None:
    c = "check_method"
    buffer = io.BytesIO()
    try:
        torch.save(method.state_dict(), buffer)
    except Exception as exc:
        _fail(c, method_cls, f"state_dict() cannot be saved with torch.save ({type(exc).__name__}: {exc})",
              "hold tensors, arrays and plain Python values only")
    buffer.seek(0)
    fresh = method_cls(config, spec=spec, seed=99)
    fresh.load_state_dict(torch.load(buffer, weights_only=False))
    got = [*_arrays(fresh.state_dict()), _probe(fresh, spec.action_kind, training=False,
                                                 horizon=FakeTaskSampler().horizon)]
    if not _same(got, expected):
        _fail(c, method_cls, "a method given load_state_dict(m.state_dict()) behaves differently from m",
              "state_dict must hold everything learned (weights, normalisers, flags) and load_state_dict restore it")


def _check_agent_side(method_cls: type[Method], method: Method, agent_cls: type[Agent] | None,
                      agent_config: ComponentConfig | None, kind: ActionKind, steps: int) -> None:
    c = "check_method"
    allowed = {"policy_kwargs", "algo_kwargs"}
    agents: Iterable[type[Agent]] = [agent_cls] if agent_cls is not None else []
    for cls in agents:
        if method_cls.agents is not None and cls.name not in method_cls.agents:
            continue
        info = AgentInfo.of(cls)
        method_cls.check_agent(method.config, info)  # a refused pairing raises its ConfigError here
        extra = method.agent_kwargs(info)
        if not isinstance(extra, dict) or set(extra) - allowed:
            _fail(c, method_cls, f"agent_kwargs() returned {extra!r}", f"return a dict with keys among {allowed}")
        callbacks = method.callbacks()
        from stable_baselines3.common.callbacks import BaseCallback

        if not isinstance(callbacks, list) or not all(isinstance(cb, BaseCallback) for cb in callbacks):
            _fail(c, method_cls, f"callbacks() returned {callbacks!r}", "return a list of SB3 BaseCallback objects")
        cfg = agent_config or small_agent_config(cls)
        venv = method.wrap_env(fake_vec_env(kind, n_envs=int(getattr(cfg, "n_envs", 1)),
                                            episodes_per_trial=method.episodes_per_trial), training=True)
        agent = cls(cfg, venv, seed=0, policy_kwargs=extra.get("policy_kwargs"),
                    algo_kwargs=extra.get("algo_kwargs"))
        agent.learn(steps, callbacks)
        if not all(np.isfinite(a).all() for a in _arrays(method.state_dict())):
            _fail(c, method_cls, f"state_dict() holds NaN or infinite values after {steps} steps with {cls.name}",
                  "check the method's online losses")


__all__ = [
    "ContractError",
    "FakeConfig",
    "FakeTaskEnv",
    "FakeTaskSampler",
    "check_agent",
    "check_arm",
    "check_encoder",
    "check_method",
    "check_task_sampler",
    "fake_dataset",
    "fake_spec",
    "fake_vec_env",
    "make_plugin",
    "small_agent_config",
]
