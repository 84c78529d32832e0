"""PPO-EP (environment probing, Zhou et al., 2019): probe each episode, embed the probe, condition the policy.

Pretraining (offline, deducted from the budget): the embedding and the embedding-conditioned prediction model
learn from the prediction loss, the probing policy from the prediction-gain reward (REINFORCE). Then all three
are frozen; during policy learning every episode starts with ``probe_steps`` probing steps, hidden from the task
policy, whose embedding is appended to every observation of the episode. Those probing steps are env transitions:
``ProbeBudget`` charges them to the agent's budget, so that agent steps + probing steps fill the policy budget.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper

from metazoo.datasets import TransitionDataset, collect_random
from metazoo.errors import ConfigError
from metazoo.fitting import Fit
from metazoo.history import encode_actions, transition_rows
from metazoo.interfaces import EnvSpec, Method, PretrainContext, Task
from metazoo_ep.config import EpConfig
from metazoo_ep.networks import EpModels, ProbePolicy, prediction_gain


class ProbeCounter:
    """Probing steps taken in the training envs during policy learning (saved with the method)."""

    def __init__(self) -> None:
        self.steps = 0


class EpObservation(VecEnvWrapper):
    """Runs the probing phase at the start of every episode; observations become ``[s_t, e]``.

    ``e`` is computed from this episode's probe rows only and stays fixed until the episode ends.
    ``self.probe_rows`` / ``self.probe_mask`` hold each env's last probe trajectory ([s, a, r, s'] rows).
    """

    def __init__(self, venv: VecEnv, method: Ep, *, counter: ProbeCounter | None) -> None:
        c = method.config
        space = gym.spaces.Box(-np.inf, np.inf, shape=(method.spec.obs_dim + c.embedding_dim,), dtype=np.float32)
        super().__init__(venv, observation_space=space)
        self.method, self.spec, self.counter = method, method.spec, counter
        n = venv.num_envs
        self.probe_rows = np.zeros((n, c.probe_steps, self.spec.transition_dim), dtype=np.float32)
        self.probe_mask = np.zeros((n, c.probe_steps), dtype=np.float32)
        self.embeddings = np.zeros((n, c.embedding_dim), dtype=np.float32)

    def _join(self, obs: np.ndarray) -> np.ndarray:
        return np.concatenate([np.asarray(obs, dtype=np.float32).reshape(len(obs), -1), self.embeddings], axis=1)

    def reset(self) -> np.ndarray:
        self.unwrapped.set_options({"new_trial": True})
        obs = np.array(self.venv.reset(), copy=True)
        self._probe(np.arange(self.num_envs), obs)
        return self._join(obs)

    def step_async(self, actions: np.ndarray) -> None:
        self.venv.step_async(actions)

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        obs = np.array(obs, copy=True)
        done_idx = np.flatnonzero(dones)
        for i in done_idx:
            final = np.asarray(infos[i]["terminal_observation"], dtype=np.float32).reshape(-1)
            infos[i]["terminal_observation"] = np.concatenate([final, self.embeddings[i]])
        if len(done_idx):
            self._probe(done_idx, obs)
        return self._join(obs), rewards, dones, infos

    @torch.no_grad()
    def _probe(self, envs: np.ndarray, obs: np.ndarray) -> None:
        """Probe ``envs`` (their episodes just began at ``obs``) in lockstep; rewrites ``obs`` in place."""
        c, spec = self.method.config, self.spec
        self.probe_rows[envs] = 0.0
        self.probe_mask[envs] = 0.0
        current = {int(i): obs[i].astype(np.float32) for i in envs}
        active = list(current)
        for k in range(c.probe_steps):
            if not active:
                break
            states = np.stack([current[i] for i in active])
            actions, _ = self.method.probe_policy.act(torch.as_tensor(states), deterministic=True)
            for j, i in enumerate(active.copy()):
                nxt, reward, terminated, truncated, _ = self.venv.env_method("step", actions[j], indices=[i])[0]
                self.probe_rows[i, k] = transition_rows(states[j:j + 1], actions[j:j + 1], np.array([reward]),
                                                        np.asarray(nxt)[None], spec)[0]
                self.probe_mask[i, k] = 1.0
                current[i] = np.asarray(nxt, dtype=np.float32)
                if terminated or truncated:
                    active.remove(i)
            if self.counter is not None:
                self.counter.steps += len(states)
        ended = set(envs.tolist()) - set(active)
        for i in envs:
            i = int(i)
            if c.reset_after_probe or i in ended:
                current[i] = np.asarray(self.venv.env_method("reset", indices=[i], options={"same_task": True})[0][0])
            obs[i] = current[i]
        rows, mask = torch.as_tensor(self.probe_rows[envs]), torch.as_tensor(self.probe_mask[envs])
        self.embeddings[envs] = self.method.models.embed(rows, mask).numpy()


class ProbeBudget(BaseCallback):
    """Charges probing steps to the agent's budget, so that agent steps plus probing steps fill it.

    Before each rollout (PPO) or collection (SAC) is sized, the ``learn`` call's total shrinks by the probing
    steps taken since the last charge. The agent then cuts its last rollout to what is left and learns from
    every transition it collected (stopping from ``_on_step`` instead would make SB3 drop that rollout
    untrained). Agent steps plus probing steps reach the call's budget and pass it by at most the probes
    taken during its last rollout. Probes from before this callback was made are not charged: the trainer
    deducts them from what it asks ``learn`` for.
    """

    def __init__(self, counter: ProbeCounter) -> None:
        super().__init__()
        self.counter = counter
        self.charged = counter.steps

    def _charge(self) -> None:
        self.model._total_timesteps -= self.counter.steps - self.charged
        self.charged = self.counter.steps

    def _on_training_start(self) -> None:
        self._charge()  # the probes of the first reset, which SB3 runs before this

    def _on_rollout_end(self) -> None:
        self._charge()

    def _on_step(self) -> bool:
        return True


class Ep(Method):
    """PPO-EP (Zhou et al., 2019): a pretrained probing policy and embedding, frozen; the policy sees [s, e]."""

    name = "ep"
    config_model = EpConfig
    config: EpConfig

    def __init__(self, config: EpConfig, *, spec: EnvSpec, seed: int = 0) -> None:
        super().__init__(config, spec=spec, seed=seed)
        torch.manual_seed(seed)
        self.probe_policy = ProbePolicy(spec, config.probe_hidden, config.probe_init_log_std)
        self.models = EpModels(config, spec)
        self.model_optimizer = torch.optim.Adam(self.models.parameters(), lr=config.learning_rate)
        self.probe_optimizer = torch.optim.Adam(self.probe_policy.parameters(), lr=config.probe_learning_rate)
        self.counter = ProbeCounter()
        self.pretrained = False

    @property
    def extra_env_steps(self) -> int:
        """Probing steps taken during policy learning (the agent does not see them; they count)."""
        return self.counter.steps

    # --- pretraining --------------------------------------------------------------------------
    def pretrain(self, ctx: PretrainContext) -> int:
        if self.pretrained:
            return 0
        c = self.config
        tasks = ctx.draw_tasks(c.offline_tasks)
        data = collect_random(ctx.sampler, tasks, min(c.offline_steps, ctx.budget // 2), self.spec, seed=ctx.seed,
                              progress=ctx.progress)
        per_iteration = c.probe_batch * c.probe_steps
        iterations = min(c.probe_iterations, (ctx.budget - data.size) // per_iteration)
        if iterations < 1:
            raise ConfigError(f"a budget of {ctx.budget} steps leaves no room for PPO-EP's probe pretraining; raise "
                              "experiment.total_steps or lower method.offline_steps / method.probe_batch")
        probe_steps = self.fit(data, ctx.sampler, tasks, iterations, ctx)
        return data.size + probe_steps

    def fit(self, data: TransitionDataset, sampler: Any, tasks: list[Task], iterations: int,
            ctx: PretrainContext | None = None) -> int:
        """Alternate prediction-loss updates of (embedding, f, f0) and REINFORCE updates of the probing policy.

        Returns the env steps the probe rollouts took.
        """
        c = self.config
        rng = np.random.default_rng(self.seed)
        actions = encode_actions(data.actions, self.spec)
        self.models.set_normalisation(torch.as_tensor(data.obs), torch.as_tensor(actions),
                                      torch.as_tensor(data.next_obs))
        by_task = [np.flatnonzero(data.task == t) for t in range(len(tasks))]
        with_data = np.flatnonzero([len(i) > 0 for i in by_task])  # a tiny dataset may skip some tasks
        envs = [gym.wrappers.TimeLimit(sampler.make_env(self.spec.action_kind), max_episode_steps=sampler.horizon)
                for _ in range(c.probe_batch)]
        used = 0

        def batches(it: int) -> list[tuple]:
            nonlocal used
            chosen = with_data[rng.integers(len(with_data), size=c.probe_batch)]
            rows, mask, log_prob, steps = self.rollout(envs, [tasks[t] for t in chosen], seed=self.seed + 1000 * it)
            used += steps
            index = np.stack([rng.choice(by_task[t], size=c.prediction_batch) for t in chosen])
            batch = {"obs": torch.as_tensor(data.obs[index]), "actions": torch.as_tensor(actions[index]),
                     "next_obs": torch.as_tensor(data.next_obs[index])}
            return [(rows, mask, log_prob, batch)]

        self.probe_fit(iterations).run(lambda b: self.losses(*b), self.optimizers, batches,
                                       progress=ctx.progress if ctx else None, log=ctx.log if ctx else None)
        for env in envs:
            env.close()
        self._freeze()
        return used

    def rollout(self, envs: list[gym.Env], tasks: list[Task], seed: int) -> tuple[
        torch.Tensor, torch.Tensor, torch.Tensor, int
    ]:
        """Stochastic probe trajectories, one per env and task: rows, mask, summed log-probs, steps taken."""
        c, spec = self.config, self.spec
        rows = np.zeros((len(envs), c.probe_steps, spec.transition_dim), dtype=np.float32)
        mask = np.zeros((len(envs), c.probe_steps), dtype=np.float32)
        log_prob = torch.zeros(len(envs))
        obs = []
        for j, (env, task) in enumerate(zip(envs, tasks, strict=True)):
            env.unwrapped.set_task(task)
            obs.append(env.reset(seed=seed + j)[0])
        states, alive, steps = np.asarray(obs, dtype=np.float32), np.ones(len(envs), dtype=bool), 0
        for k in range(c.probe_steps):
            act, lp = self.probe_policy.act(torch.as_tensor(states), deterministic=False)
            log_prob = log_prob + lp * torch.as_tensor(alive, dtype=torch.float32)
            for j in np.flatnonzero(alive):
                nxt, reward, terminated, truncated, _ = envs[j].step(act[j])
                rows[j, k] = transition_rows(states[j:j + 1], act[j:j + 1], np.array([reward]), nxt[None], spec)[0]
                mask[j, k] = 1.0
                states[j] = nxt
                alive[j] = not (terminated or truncated)
                steps += 1
        return torch.as_tensor(rows), torch.as_tensor(mask), log_prob, steps

    @staticmethod
    def probe_fit(iterations: int) -> Fit:
        """The shared fitting loop, set up for ``iterations`` probe iterations (one batch each)."""
        return Fit("ep", epochs=iterations, diverged="PPO-EP loss", fix="lower method.learning_rate",
                   label="ep probe", unit="iterations", show=("prediction_gain", "gain"))

    @property
    def optimizers(self) -> tuple[torch.optim.Optimizer, torch.optim.Optimizer]:
        return self.model_optimizer, self.probe_optimizer

    def losses(self, rows: torch.Tensor, mask: torch.Tensor, log_prob: torch.Tensor,
               batch: Mapping[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        """Both learners' losses; "total" sums them (they share no parameter, so one backward trains both).

        The probing policy's reward is the prediction gain before the step, detached.
        """
        epi, vanilla = self.models.prediction_errors(batch, self.models.embed(rows, mask))
        loss = epi.mean() + vanilla.mean()
        reward = prediction_gain(epi, vanilla)
        policy_loss = -((reward - reward.mean()) * log_prob).mean()
        return {"total": loss + policy_loss, "prediction_loss": loss, "policy_loss": policy_loss,
                "epi_error": epi.detach().mean(), "vanilla_error": vanilla.detach().mean(),
                "prediction_gain": reward.mean()}

    def update(self, rows: torch.Tensor, mask: torch.Tensor, log_prob: torch.Tensor,
               batch: Mapping[str, torch.Tensor]) -> dict[str, float]:
        """One step of both learners on one probe batch; the mean losses."""
        return self.probe_fit(1).run(lambda b: self.losses(*b), self.optimizers,
                                     lambda _: [(rows, mask, log_prob, batch)])[0]

    def _freeze(self) -> None:
        self.pretrained = True
        for module in (self.models, self.probe_policy):
            module.eval()
            for p in module.parameters():
                p.requires_grad_(False)

    # --- policy learning ----------------------------------------------------------------------
    def wrap_env(self, venv: VecEnv, *, training: bool) -> VecEnv:
        return EpObservation(venv, self, counter=self.counter if training else None)

    def callbacks(self) -> list[BaseCallback]:
        return [ProbeBudget(self.counter)]

    def state_dict(self) -> dict[str, Any]:
        return {"models": self.models.state_dict(), "probe_policy": self.probe_policy.state_dict(),
                "model_optimizer": self.model_optimizer.state_dict(),
                "probe_optimizer": self.probe_optimizer.state_dict(),
                "probe_steps": self.counter.steps, "pretrained": self.pretrained}

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        self.models.load_state_dict(state["models"])
        self.probe_policy.load_state_dict(state["probe_policy"])
        self.model_optimizer.load_state_dict(state["model_optimizer"])
        self.probe_optimizer.load_state_dict(state["probe_optimizer"])
        self.counter.steps = int(state["probe_steps"])
        if state["pretrained"]:
            self._freeze()
