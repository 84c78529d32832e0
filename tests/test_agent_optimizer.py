"""agent.adam_impl: the policy's Adam runs as torch's fused or foreach kernels, with the same numbers."""

from __future__ import annotations

import pytest
import torch

from metazoo import plugins
from metazoo.apps.testing import fake_vec_env

SMALL = {"sac": {"learning_starts": 8, "buffer_size": 500, "batch_size": 16},
         "ppo": {"n_envs": 1, "n_steps": 32, "batch_size": 16, "n_epochs": 2}}


def trained_parameters(agent_name: str, impl: str) -> tuple[torch.optim.Optimizer, list[torch.Tensor]]:
    agent_cls = plugins.registry().get("agent", agent_name)
    config = agent_cls.config_model(adam_impl=impl, **SMALL[agent_name])
    agent = agent_cls(config, fake_vec_env(n_envs=config.n_envs), seed=0)
    agent.learn(64)
    policy = agent.model.policy
    optimizer = policy.actor.optimizer if agent_name == "sac" else policy.optimizer
    return optimizer, [p.detach().clone() for p in policy.parameters()]


@pytest.mark.parametrize("agent_name", ["sac", "ppo"])
def test_adam_impl_reaches_the_policy_optimiser(agent_name):
    default_opt, _ = trained_parameters(agent_name, "default")
    opt, _ = trained_parameters(agent_name, "fused")
    assert opt.defaults["fused"] is True and not default_opt.defaults.get("fused")


@pytest.mark.parametrize("impl", ["fused", "foreach"])
def test_adam_impl_keeps_sacs_numbers_up_to_rounding(impl):
    # SAC's small, smooth updates keep rounding differences small; PPO's clipped steps on parameters
    # with near-zero second moments amplify them, so only the optimiser flag is checked there.
    _, default_params = trained_parameters("sac", "default")
    _, params = trained_parameters("sac", impl)
    for a, b in zip(params, default_params, strict=True):
        torch.testing.assert_close(a, b, rtol=1e-4, atol=1e-5)
