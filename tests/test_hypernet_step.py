"""The hypernetwork step probe compares like with like: twins equal at initialisation, equal steps at e = 0."""

from __future__ import annotations

import pytest
import torch
from conftest import load_benchmark


@pytest.fixture(scope="module")
def probe():
    return load_benchmark("hypernet_step")


def test_the_plain_twin_is_the_generated_network_at_initialisation(probe):
    hyper, plain = probe.twin_networks(3, 5, [8, 8], seed=0)
    x, e = torch.randn(16, 3), torch.randn(16, 5)
    torch.testing.assert_close(hyper(x, e), plain(x))


def test_a_zero_embedding_steps_like_the_plain_network_and_a_larger_one_further(probe):
    zero = probe.step_ratios(torch.zeros(32, 5), [8, 8])
    assert zero == pytest.approx([1.0, 1.0, 1.0], abs=1e-5)
    small, large = (probe.step_ratios(torch.tanh(s * torch.randn(32, 5, generator=torch.Generator().manual_seed(0))),
                                      [8, 8]) for s in (0.3, 3.0))
    assert all(1.0 < a < b for a, b in zip(small, large, strict=True))
