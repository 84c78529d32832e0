"""PEARL as a metazoo method: the windowed observation is the context, the encoder lives in the policy."""

from __future__ import annotations

from typing import Any

from stable_baselines3.common.vec_env import VecEnv

from metazoo.errors import ConfigError
from metazoo.interfaces import AgentInfo, EnvSpec, Method
from metazoo.sequences import WindowLayout, WindowObservation, WindowReplayBuffer
from metazoo_pearl.buffer import TrialReplayBuffer
from metazoo_pearl.config import PearlConfig
from metazoo_pearl.networks import PearlExtractor, PearlPPOPolicy, PearlSACPolicy


class Pearl(Method):
    """PEARL (Rakelly et al., 2019): posterior sampling of z from a product-of-Gaussians context encoder.

    The policy sees ``[s | z]``, z ~ q(z | c) with c the current trial's last ``context_size``
    transitions (empty, hence the prior, at the start of a trial). The encoder is trained by the
    critic (value) loss plus ``kl_weight`` x KL(q || N(0, I)); the actor sees z detached.
    """

    name = "pearl"
    config_model = PearlConfig
    config: PearlConfig

    def __init__(self, config: PearlConfig, *, spec: EnvSpec, seed: int = 0) -> None:
        super().__init__(config, spec=spec, seed=seed)
        self.layout = WindowLayout.of(spec, config.context_size)

    @classmethod
    def check_agent(cls, config: PearlConfig, agent: AgentInfo) -> None:  # type: ignore[override]
        if config.context == "task" and agent.on_policy:
            raise ConfigError(f"method.context=task samples contexts from a replay buffer, which {agent.name} does "
                              "not have; use an off-policy agent (--agent sac) or method.context=trailing")

    def wrap_env(self, venv: VecEnv, *, training: bool) -> VecEnv:
        return WindowObservation(venv, self.spec, length=self.config.context_size, reset_on="trial")

    def encoder_kwargs(self) -> dict[str, Any]:
        """Constructor arguments of the policy's ``PosteriorEncoder``."""
        c = self.config
        columns = self.layout.row_dim if c.use_next_obs else self.layout.row_dim - self.spec.obs_dim
        return {"input_dim": columns, "latent_dim": c.latent_dim, "hidden": list(c.encoder_hidden),
                "min_variance": c.min_variance}

    def agent_kwargs(self, agent: AgentInfo) -> dict[str, dict[str, Any]]:
        policy_kwargs: dict[str, Any] = {
            "features_extractor_class": PearlExtractor,
            "features_extractor_kwargs": {"layout": self.layout, "kl_weight": self.config.kl_weight},
            "context_encoder_kwargs": self.encoder_kwargs(),
        }
        if agent.on_policy:
            return {"policy_kwargs": policy_kwargs, "algo_kwargs": {"policy": PearlPPOPolicy}}
        if self.config.context == "task":
            buffer: dict[str, Any] = {"replay_buffer_class": TrialReplayBuffer, "replay_buffer_kwargs": {
                "layout": self.layout, "context_groups": self.config.context_groups}}
        else:
            buffer = {"replay_buffer_class": WindowReplayBuffer,
                      "replay_buffer_kwargs": {"layout": self.layout, "share_rows": True}}
        return {"policy_kwargs": policy_kwargs, "algo_kwargs": {"policy": PearlSACPolicy, **buffer}}
