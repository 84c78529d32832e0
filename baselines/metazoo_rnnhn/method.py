"""RNN-HN as a metazoo method: a GRU task encoder trained end to end by the RL loss feeds a hypernetwork
that generates the actor and the critic, whose base networks see the state only."""

from __future__ import annotations

from typing import Any

from stable_baselines3.common.vec_env import VecEnv

from metazoo.interfaces import AgentInfo, Method
from metazoo.sequences import WindowLayout, WindowObservation, WindowReplayBuffer
from metazoo_rnnhn.config import RNNHNConfig
from metazoo_rnnhn.networks import RecurrentTaskEncoder, hyper_kwargs


class RNNHN(Method):
    """RNN-HN (Beck et al., 2022): recurrent encoder -> 25-d embedding -> hypernetwork -> base actor / critic."""

    name = "rnn-hn"
    config_model = RNNHNConfig
    config: RNNHNConfig

    def wrap_env(self, venv: VecEnv, *, training: bool) -> VecEnv:
        return WindowObservation(venv, self.spec, length=self.config.history_length, reset_on="trial")

    def agent_kwargs(self, agent: AgentInfo) -> dict[str, dict[str, Any]]:
        c = self.config
        kwargs = hyper_kwargs(agent.on_policy, self.spec.obs_dim, c.hyper_layers)
        kwargs["policy_kwargs"].update(
            features_extractor_class=RecurrentTaskEncoder,
            features_extractor_kwargs={"spec": self.spec, "length": c.history_length,
                                       "embed_dim": c.task_embed_dim, "hidden_size": c.hidden_size},
        )
        if not agent.on_policy:  # windows rebuilt at sample time; actor and critic each train their own GRU
            kwargs["algo_kwargs"].update(replay_buffer_class=WindowReplayBuffer,
                                         replay_buffer_kwargs={"layout": WindowLayout.of(self.spec, c.history_length)})
        return kwargs
