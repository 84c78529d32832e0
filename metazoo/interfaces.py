"""The architecture of metazoo in one file: the abstract bases every plugin implements.

A training run ties five kinds of component together (what ``metazoo.train.Trainer`` does)::

    from metazoo.envs import make_vec_env, spec_of

    sampler = TaskSampler(family_config, seed=seed)          # the task family
    sets = sampler.task_sets()                               # {"train": (...), "moderate": (...), ...}
    spec = spec_of(sampler, action_kind)                     # EnvSpec.of(sampler.make_env(kind), sampler.horizon)
    method = Method(method_config, spec=spec, seed=seed)
    used = method.pretrain(PretrainContext(sampler, sets["train"], budget=total_steps, seed=seed))
    venv = make_vec_env(sampler, sets["train"], n_envs=n_envs, action_kind=action_kind,
                        episodes_per_trial=method.episodes_per_trial, seed=seed)
    venv = method.wrap_env(venv, training=True)              # the observation pipeline
    agent = Agent(agent_config, venv, seed=seed, **method.agent_kwargs(AgentInfo.of(Agent)))
    agent.learn(total_steps - used, [*method.callbacks(), evaluation_and_checkpoints])
    agent.save(folder)                                       # later, on an agent built the same way:
    agent.load(folder)                                       # restores it in place

Encoders and ARMs are torch modules that methods build by name from the registry, so that a user
can swap, say, an LSTM task encoder for a GRU one without touching the method.
"""

from __future__ import annotations

import itertools
from abc import ABC, abstractmethod
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, ClassVar, Literal

import gymnasium as gym
import numpy as np
import torch
from pydantic import BaseModel, ConfigDict

from metazoo.config import ComponentConfig

if TYPE_CHECKING:
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.vec_env import VecEnv

ActionKind = Literal["discrete", "continuous"]
ParamValue = float | int | str


# --------------------------------------------------------------------------------------------
# Tasks
# --------------------------------------------------------------------------------------------


class Task(BaseModel):
    """One MDP of a family, as data: ``Task(family="pendulum", params=(("length", 1.2), ("mass", 0.8)))``."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    family: str
    params: tuple[tuple[str, ParamValue], ...]

    @classmethod
    def of(cls, family: str, **params: ParamValue) -> Task:
        return cls(family=family, params=tuple(sorted(params.items())))

    @property
    def values(self) -> dict[str, ParamValue]:
        return dict(self.params)

    @property
    def id(self) -> str:
        return f"{self.family}[" + ",".join(f"{k}={v}" for k, v in self.params) + "]"

    def __str__(self) -> str:
        return self.id


class TaskDistribution(BaseModel):
    """A named environment of a task set: an explicit, finite list of tasks drawn uniformly.

    The paper's (and CaDM's) protocol resamples the parameters at every reset from discrete sets;
    ``TaskDistribution.product`` builds the Cartesian product of those sets.
    """

    model_config = ConfigDict(frozen=True, extra="forbid")

    name: str
    tasks: tuple[Task, ...]

    @classmethod
    def product(cls, name: str, family: str, **values: Sequence[ParamValue]) -> TaskDistribution:
        keys = sorted(values)
        combos = itertools.product(*(values[k] for k in keys))
        return cls(name=name, tasks=tuple(Task.of(family, **dict(zip(keys, c, strict=True))) for c in combos))

    def sample(self, rng: np.random.Generator) -> Task:
        return self.tasks[int(rng.integers(len(self.tasks)))]

    def __len__(self) -> int:
        return len(self.tasks)


TaskSets = Mapping[str, tuple[TaskDistribution, ...]]
"""Regime name -> the environments of that regime. ``"train"`` is always present."""


class TaskEnv(gym.Env):
    """A gymnasium env whose MDP can be switched to another task of its family in place."""

    task: Task | None = None

    @abstractmethod
    def set_task(self, task: Task) -> None:
        """Switch the dynamics / reward to ``task``; takes effect from the next ``reset``."""


# --------------------------------------------------------------------------------------------
# Components
# --------------------------------------------------------------------------------------------


class Component(ABC):  # noqa: B024 - a marker base: subclasses define the abstract methods
    """Anything registered by name. ``config_model`` validates its section of the experiment."""

    name: ClassVar[str] = ""
    config_model: ClassVar[type[ComponentConfig]] = ComponentConfig


class TaskSampler(Component):
    """A task family: its named task sets and how to build an env for one of its tasks.

    Protocol::

        sampler = Family(config, seed=0)
        sets = sampler.task_sets()            # "train" first, then the test regimes
        env = sampler.make_env(action_kind)   # a TaskEnv; sampler.horizon steps per episode
        env.set_task(sets["train"][0].tasks[0]); env.reset(seed=0)
    """

    #: The action kinds this family can offer. SAC needs "continuous".
    action_kinds: ClassVar[tuple[ActionKind, ...]] = ("continuous",)
    #: "return" for reward-based families, "success" for Meta-World-style success rates.
    metric: ClassVar[Literal["return", "success"]] = "return"

    def __init__(self, config: ComponentConfig, *, seed: int = 0) -> None:
        self.config = config
        self.seed = seed

    @property
    @abstractmethod
    def horizon(self) -> int:
        """Steps per episode before truncation."""

    @abstractmethod
    def task_sets(self) -> TaskSets:
        """Every named task set of the family: ``{"train": ..., "moderate": ..., "extreme": ...}``."""

    @abstractmethod
    def make_env(self, action_kind: ActionKind) -> TaskEnv:
        """A fresh single env of this family with the requested action space."""

    def version(self) -> str:
        """A string that changes whenever the task sets change; hashed into every run."""
        return "1"


@dataclass(frozen=True)
class EnvSpec:
    """What a method needs to know about the env before it sees one."""

    obs_dim: int
    action_dim: int
    action_kind: ActionKind
    horizon: int
    action_low: np.ndarray | None = None
    action_high: np.ndarray | None = None

    @classmethod
    def of(cls, env: gym.Env, horizon: int) -> EnvSpec:
        obs_dim = int(np.prod(env.observation_space.shape))
        space = env.action_space
        if isinstance(space, gym.spaces.Discrete):
            return cls(obs_dim, int(space.n), "discrete", horizon)
        return cls(obs_dim, int(np.prod(space.shape)), "continuous", horizon, space.low, space.high)

    @property
    def transition_dim(self) -> int:
        """Width of one (s, a, r, s') row of a history window."""
        return 2 * self.obs_dim + self.action_dim + 1


class Encoder(torch.nn.Module, Component):
    """Maps a window of past transitions to a task embedding.

    Protocol::

        enc = Encoder(config, input_dim=spec.transition_dim)
        z = enc(window, mask)          # window (B, H, input_dim), mask (B, H) -> z (B, enc.output_dim)

    Windows are chronological, valid rows first and zero rows after (as ``metazoo.history`` builds
    them); ``mask`` is 1 where a row is real.
    """

    def __init__(self, config: ComponentConfig, *, input_dim: int) -> None:
        torch.nn.Module.__init__(self)
        self.config = config
        self.input_dim = input_dim

    @property
    @abstractmethod
    def output_dim(self) -> int:
        """The size of z."""

    @abstractmethod
    def forward(self, window: torch.Tensor, mask: torch.Tensor) -> torch.Tensor: ...


class ARM(torch.nn.Module, Component):
    """An abstract representation model: a learned model over the state space with its own losses.

    Protocol::

        arm = ARM(config, spec=spec)
        losses = arm.losses(batch)     # {"total": ..., "transition": ..., ...}, batch from a dataset
        losses["total"].backward()
        x = arm.represent(obs, window, mask)   # what a policy sees, (B, arm.output_dim)
    """

    def __init__(self, config: ComponentConfig, *, spec: EnvSpec) -> None:
        torch.nn.Module.__init__(self)
        self.config = config
        self.spec = spec

    @property
    @abstractmethod
    def output_dim(self) -> int:
        """The size of the representation a policy sees."""

    @abstractmethod
    def losses(self, batch: Mapping[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        """Every loss term of the model on ``batch``; the key ``"total"`` is what is minimised."""

    @abstractmethod
    def represent(self, obs: torch.Tensor, window: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """The representation of ``obs`` given the history ``window`` that precedes it."""


@dataclass(frozen=True)
class AgentInfo:
    """What a method may know about the agent it is paired with, without importing it."""

    name: str
    on_policy: bool
    action_kinds: tuple[ActionKind, ...]

    @classmethod
    def of(cls, agent_cls: type[Agent]) -> AgentInfo:
        return cls(agent_cls.name, agent_cls.on_policy, agent_cls.action_kinds)


class Agent(Component):
    """An RL learner. Built on stable-baselines3; it learns on whatever observation it is given.

    Protocol::

        agent = Agent(config, venv, seed=0, policy_kwargs={...}, algo_kwargs={...}, logdir=path)
        agent.learn(steps, callbacks)                 # continues from agent.num_timesteps
        actions, state = agent.predict(obs, state, episode_start, deterministic=True)
        agent.save(path)
        agent.load(path)      # in place, on an agent built with the same config and env
    """

    on_policy: ClassVar[bool] = True
    action_kinds: ClassVar[tuple[ActionKind, ...]] = ("discrete", "continuous")

    @abstractmethod
    def __init__(
        self,
        config: ComponentConfig,
        env: VecEnv,
        *,
        seed: int,
        policy_kwargs: Mapping[str, Any] | None = None,
        algo_kwargs: Mapping[str, Any] | None = None,
        logdir: str | None = None,
    ) -> None: ...

    @property
    @abstractmethod
    def num_timesteps(self) -> int:
        """Environment steps the agent has learned from so far."""

    @property
    def gamma(self) -> float:
        return float(getattr(self.config, "gamma", 0.99))

    @abstractmethod
    def learn(self, steps: int, callbacks: Sequence[BaseCallback] = ()) -> None:
        """Learn for ``steps`` more environment steps, rounded down to a multiple of the env count, never more.

        Stopping at the budget is what gives every method the same number of transitions.
        """

    @abstractmethod
    def predict(
        self, obs: np.ndarray, state: Any = None, episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]:
        """Actions for a batch of observations (and the next recurrent state, if any)."""

    @abstractmethod
    def save(self, path: str) -> None:
        """Write everything needed to continue learning (weights, optimiser, replay buffer)."""

    @abstractmethod
    def load(self, path: str) -> None:
        """Restore what ``save`` wrote, in place, onto an agent built with the same config."""


@dataclass
class PretrainContext:
    """What a method's offline phase receives."""

    sampler: TaskSampler
    train_tasks: tuple[TaskDistribution, ...]
    budget: int
    seed: int
    progress: Any = None  # metazoo.progress.Progress or None
    log: Any = None  # callable(metrics: dict) or None
    extras: dict[str, Any] = field(default_factory=dict)

    def draw_tasks(self, count: int) -> list[Task]:
        """``count`` distinct training tasks for offline data, drawn with the run's seed (0: all of them)."""
        pool = [t for d in self.train_tasks for t in d.tasks]
        size = len(pool) if count == 0 else min(count, len(pool))
        chosen = np.random.default_rng(self.seed).choice(len(pool), size=size, replace=False)
        return [pool[i] for i in chosen]


class Method(Component):
    """The recipe that ties encoders, ARMs and an agent together.

    Protocol::

        Method.check_agent(config, agent_info)         # when the experiment is resolved: refuse unusable pairings
        Method.check_tasks(sets)                       # before a run exists: refuse unusable task sets
        method = Method(config, spec=spec, seed=0)
        used = method.pretrain(ctx)                    # offline transitions consumed (0 if none)
        venv = method.wrap_env(venv, training=True)    # the observation pipeline
        kwargs = method.agent_kwargs(agent_info)       # {"policy_kwargs": ..., "algo_kwargs": ...}
        callbacks = method.callbacks()                 # auxiliary losses during policy learning
        facts = method.summary()                       # written into results.json as "method_summary"
        state = method.state_dict(); method.load_state_dict(state)
    """

    #: Agent names this method works with; ``None`` means every registered agent.
    agents: ClassVar[tuple[str, ...] | None] = None

    def __init__(self, config: ComponentConfig, *, spec: EnvSpec, seed: int = 0) -> None:
        self.config = config
        self.spec = spec
        self.seed = seed

    @classmethod
    def check_agent(cls, config: ComponentConfig, agent: AgentInfo) -> None:
        """Raise a ConfigError if this method, so configured, cannot train ``agent``; called when an experiment
        is resolved, before anything is written."""

    @classmethod
    def check_tasks(cls, sets: TaskSets) -> None:
        """Raise a ConfigError if this method cannot run on ``sets``; called before a run folder is made."""

    @property
    def episodes_per_trial(self) -> int:
        """Episodes the env keeps one task for; histories reset at trial boundaries."""
        return int(getattr(self.config, "episodes_per_trial", 1))

    @property
    def trial_length(self) -> int:
        """Env steps of one trial: ``episodes_per_trial`` episodes of the family's horizon."""
        return self.episodes_per_trial * self.spec.horizon

    def pretrain(self, ctx: PretrainContext) -> int:
        """Offline phase before policy learning. Returns the env transitions it consumed."""
        return 0

    @property
    def extra_env_steps(self) -> int:
        """Env transitions the method took itself during policy learning, unseen by the agent (probes)."""
        return 0

    @abstractmethod
    def wrap_env(self, venv: VecEnv, *, training: bool) -> VecEnv:
        """The observation pipeline between the env and the agent."""

    def agent_kwargs(self, agent: AgentInfo) -> dict[str, dict[str, Any]]:
        """Extra arguments for the agent: ``{"policy_kwargs": {...}, "algo_kwargs": {...}}``."""
        return {}

    def callbacks(self) -> list[BaseCallback]:
        """SB3 callbacks that run the method's online losses during policy learning."""
        return []

    def summary(self) -> dict[str, Any]:
        """JSON-ready facts about the method's own training (e.g. its update counts), for ``results.json``."""
        return {}

    def state_dict(self) -> dict[str, Any]:
        """Everything learned outside the agent (ARM, encoders, optimisers)."""
        return {}

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """Restore what ``state_dict`` returned."""


COMPONENT_KINDS: dict[str, type[Component]] = {
    "task_sampler": TaskSampler,
    "encoder": Encoder,
    "arm": ARM,
    "agent": Agent,
    "method": Method,
}


def describe(components: Iterable[type[Component]]) -> list[str]:
    """One line per component: name and the first line of its docstring."""
    return [f"{c.name}: {(c.__doc__ or '').strip().splitlines()[0] if c.__doc__ else ''}" for c in components]
