"""The PPO input probe's random embeddings carry the state affinely, at the offsets and scales they claim."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import load_benchmark


@pytest.fixture(scope="module")
def probe():
    return load_benchmark("ppo_input_probe")


def _affine_r2(x: np.ndarray, s: np.ndarray) -> np.ndarray:
    features = np.c_[x, np.ones(len(x))]
    fit = features @ np.linalg.lstsq(features, s, rcond=None)[0]
    return 1 - ((fit - s) ** 2).mean(0) / s.var(0)


@pytest.mark.parametrize("condition", ["random-affine", "random-linear"])
def test_random_embeddings_are_8d_affine_maps_of_the_state(probe, condition):
    embed, dim = probe.embedding(condition, seed=3)
    states = probe.random_states(2000, seed=4)
    x = embed(states)
    assert dim == 8 and x.shape == (2000, 8)
    assert np.linalg.matrix_rank(x - x.mean(0), tol=1e-3) == 3  # 8 coordinates, 3 degrees of freedom
    assert (_affine_r2(x, states) > 0.999).all()


def test_random_linear_is_standardised_and_random_affine_is_offset(probe):
    states = probe.random_states(5000, seed=0)  # the draw the statistics of seed 0 come from
    linear = probe.embedding("random-linear", seed=0)[0](states)
    np.testing.assert_allclose(linear.mean(0), 0, atol=1e-4)
    np.testing.assert_allclose(linear.std(0), 1, atol=1e-3)
    offsets = probe.embedding("random-affine", seed=0)[0](states).mean(0)
    assert np.abs(offsets).max() > 1.0  # b in [-6, 6] shifts the coordinates away from 0


def test_state_is_the_observation_itself_and_unknown_conditions_are_refused(probe):
    states = probe.random_states(10, seed=0)
    embed, dim = probe.embedding("state", seed=0)
    assert dim == 3 and np.array_equal(embed(states), states)
    with pytest.raises(ValueError, match="unknown condition 'x'"):
        probe.embedding("x", seed=0)


def test_emerald_affine_is_the_least_squares_affine_fit_of_psi(probe, monkeypatch):
    weights = np.random.default_rng(0).normal(size=(3, 8)).astype(np.float32)

    def fake_psi(seed):  # a bent map of the state, standing in for a fitted ARM's psi
        return (lambda s: np.tanh(s @ weights) + 2.0), 8

    monkeypatch.setattr(probe, "emerald_psi", fake_psi)
    states = probe.random_states(5000, seed=1)
    psi = fake_psi(1)[0](states)
    affine, dim = probe.embedding("emerald-affine", seed=1)
    x = affine(states)
    assert dim == 8
    assert (_affine_r2(x, states) > 0.999).all()  # affine in the state...
    residual = psi - x
    np.testing.assert_allclose(np.c_[states, np.ones(len(states))].T @ residual / len(states), 0, atol=1e-4)
    assert (residual**2).mean() > 1e-3  # ...and not psi itself, which bends


def test_emerald_x_standardised_is_psi_shifted_and_scaled_to_zero_mean_and_unit_spread(probe, monkeypatch):
    weights = np.random.default_rng(0).normal(size=(3, 8)).astype(np.float32)

    def fake_psi(seed):
        return (lambda s: 3.0 * np.tanh(s @ weights) + 2.0), 8

    monkeypatch.setattr(probe, "emerald_psi", fake_psi)
    states = probe.random_states(5000, seed=2)  # the draw the statistics of seed 2 come from
    x, dim = probe.embedding("emerald-x-standardised", seed=2)
    assert dim == 8
    np.testing.assert_allclose(x(states).mean(0), 0, atol=1e-4)
    np.testing.assert_allclose(x(states).std(0), 1, atol=1e-3)
    bent = np.tanh(states @ weights)
    np.testing.assert_allclose(x(states), (bent - bent.mean(0)) / bent.std(0), atol=1e-3)


def test_upright_resolution_is_one_for_the_state_and_below_one_for_a_map_that_squeezes_upright(probe):
    assert probe.upright_resolution(lambda s: s) == pytest.approx(1.0, abs=1e-2)

    def squeeze(s):  # theta-dot shrunk tenfold where the pendulum stands up (cos theta = 1)
        scale = 0.1 + 0.9 * (1 - s[:, :1]) / 2
        return np.c_[s[:, :2], s[:, 2:] * scale]

    assert probe.upright_resolution(squeeze) < 0.5
