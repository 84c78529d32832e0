"""The acting-cost probe's streams reproduce the windowed LSTM they are timed against."""

from __future__ import annotations

import torch
from conftest import load_benchmark
from torch import nn


def test_both_streams_give_the_windowed_lstms_output_while_the_window_grows_and_slides():
    probe = load_benchmark("lstm_acting")
    torch.manual_seed(0)
    lstm, length = nn.LSTM(3, 5, batch_first=True), 4
    rows = torch.randn(2, 3 * length, 3)
    with torch.no_grad():
        reference = probe.window_side(lstm, length)(rows)
        for cell in (False, True):
            outs = probe.stream_side(lstm, length, cell=cell)(rows)
            assert len(outs) == len(reference) == rows.shape[1]
            for a, b in zip(outs, reference, strict=True):
                torch.testing.assert_close(a, b, rtol=1e-5, atol=1e-6)


def test_the_window_side_reads_only_the_last_rows():
    probe = load_benchmark("lstm_acting")
    torch.manual_seed(0)
    lstm = nn.LSTM(3, 5, batch_first=True)
    rows = torch.randn(1, 6, 3)
    changed = rows.clone()
    changed[:, 0] += 1.0  # outside every window of 4 from step 4 on
    with torch.no_grad():
        a, b = probe.window_side(lstm, 4)(rows), probe.window_side(lstm, 4)(changed)
    assert not torch.equal(a[3], b[3]) and torch.equal(a[4], b[4]) and torch.equal(a[5], b[5])
