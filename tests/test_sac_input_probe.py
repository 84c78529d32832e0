"""The SAC input probe's observations: the state, a standardised random 10-d compression of it, and psi."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import load_benchmark

pytest.importorskip("mujoco")


@pytest.fixture(scope="module")
def probe():
    return load_benchmark("sac_input_probe")


def test_random_linear_compresses_the_state_to_ten_standardised_coordinates(probe):
    states = probe.random_states(5000, seed=2, env_id=probe.ENV_ID)  # the draw the statistics of seed 2 use
    embed, dim = probe.embedding("random-linear", seed=2)
    x = embed(states)
    assert states.shape[1] == 17 and dim == 10 and x.shape == (5000, 10)
    np.testing.assert_allclose(x.mean(0), 0, atol=1e-3)
    np.testing.assert_allclose(x.std(0), 1, atol=1e-3)
    features = np.c_[x, np.ones(len(x))]
    residual = states - features @ np.linalg.lstsq(features, states, rcond=None)[0]
    r2 = 1 - residual.var(0) / states.var(0)
    assert 0.3 < r2.mean() < 0.9  # 10 of 17 dimensions: a real loss of state, not a rotation


def test_state_is_the_observation_and_emerald_x_is_the_fitted_psi_with_the_arm_settings(probe, monkeypatch):
    states = probe.random_states(10, seed=0, env_id=probe.ENV_ID)
    embed, dim = probe.embedding("state", seed=0)
    assert dim == 17 and np.array_equal(embed(states), states)
    calls = []
    monkeypatch.setattr(probe, "emerald_psi", lambda seed, family, settings: calls.append((seed, family, settings))
                        or ((lambda s: s[:, :10]), 10))
    assert probe.embedding("emerald-x", seed=3, arm_settings=("method.beta=1",))[1] == 10
    assert calls == [(3, "halfcheetah-volume", ("method.beta=1",))]
    with pytest.raises(ValueError, match="unknown condition 'x'"):
        probe.embedding("x", seed=0)


def test_a_runs_file_answers_only_for_the_arm_settings_it_recorded(probe, tmp_path, monkeypatch):
    runs = tmp_path / "runs.jsonl"
    runs.write_text('{"condition": "emerald-x", "seed": 0, "steps": 10, "return": 5.0, "cpu_s": 1}\n')
    trained = []

    def fake_trainer(arm_settings):
        def train(name, seed, steps):
            trained.append((name, arm_settings))
            return -1.0, 0.0
        return train

    monkeypatch.setattr(probe, "trainer", fake_trainer)
    probe.main(["--seeds", "0", "--steps", "10", "--conditions", "emerald-x", "--runs", str(runs)])
    assert trained == []  # the default settings' result is on record
    probe.main(["--seeds", "0", "--steps", "10", "--conditions", "emerald-x", "--runs", str(runs),
                "--arm-set", "method.latent_dim=32"])
    assert trained == [("emerald-x [method.latent_dim=32]", ("method.latent_dim=32",))]
    assert '"condition": "emerald-x [method.latent_dim=32]"' in runs.read_text()
