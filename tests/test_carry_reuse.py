"""benchmarks/carry_reuse.py: its 'recompute' side computes every acting step, and it refuses a method that
carries nothing."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from conftest import load_benchmark


@pytest.fixture(scope="module")
def carry_reuse():
    return load_benchmark("carry_reuse")


def test_the_recompute_side_computes_every_step_and_gives_the_same_states(carry_reuse, monkeypatch):
    from metazoo_rmf.method import RMF
    from test_recurrent import RMF_SMALL, _sac

    from metazoo.apps.testing import fake_spec

    torch.manual_seed(0)
    agent = _sac(RMF(RMF_SMALL, spec=fake_spec()), 20)
    policy, obs = agent.model.policy, np.asarray(agent.model._last_obs, dtype=np.float32)
    extractor = policy.actor.features_extractor
    computed = []
    monkeypatch.setattr(extractor, "cell", lambda x, h, cell=extractor.cell: computed.append(1) or cell(x, h))
    with torch.no_grad():
        policy.actor(torch.as_tensor(obs))
    assert len(computed) == 1
    reused = policy.carry(obs)
    assert len(computed) == 1  # carry took the actor's step from the forward pass
    carry_reuse.recompute_always(policy)
    again = policy.carry(obs)
    assert len(computed) == 2  # now carry computes it
    assert np.array_equal(again, reused)


def test_a_method_without_a_carried_state_is_refused(carry_reuse):
    with pytest.raises(SystemExit, match="carries no recurrent state"):
        carry_reuse.measure("none", "sac", chunk_steps=8, chunks=1, overrides=("agent.learning_starts=8",))
