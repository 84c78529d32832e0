"""The paper's ARM-training context (Algorithm 1) in TransitionDataset.batches, and the diagnose command."""

from __future__ import annotations

import numpy as np
import pytest
from metazoo_emerald.diagnose import main, task_snr

from metazoo.apps.testing import fake_dataset

H = 5


@pytest.fixture(scope="module")
def data():
    d = fake_dataset(steps=300)
    d.task = (np.arange(d.size) // 50) % 3  # episodes of 50 steps in 3 tasks; starts every 50
    d.start = (np.arange(d.size) // 50) * 50
    d.obs = d.obs.copy()
    d.obs[:, 0] = np.arange(d.size)  # a sample's index, readable from its batch row
    return d


def _epoch(data, seed: int = 1, **kwargs):
    return list(data.batches(24, np.random.default_rng(seed), length=H, context="task", groups=3, **kwargs))


def _group_rows(data, batch, g):
    """The indices of group g's samples and of its window's rows."""
    idx = np.flatnonzero(batch["group"].numpy() == g)
    return idx, batch["window"][g][batch["mask"][g] > 0].numpy()


def test_each_group_is_one_task_and_its_window_is_that_tasks_and_never_its_own_past(data):
    rows = data.rows()
    for seed in range(4):
        _check_epoch(data, rows, _epoch(data, seed))


def _check_epoch(data, rows, batches):
    seen = []
    for batch in batches:
        assert len(batch["window"]) == int(batch["group"].max()) + 1 <= 3
        for g in range(len(batch["window"])):
            idx, window = _group_rows(data, batch, g)
            samples = batch["obs"][idx, 0].numpy().astype(int)
            assert len(set(data.task[samples])) == 1
            # the window is a contiguous run of one episode of the same task ...
            match = [i for i in range(data.size - len(window) + 1) if np.allclose(rows[i:i + len(window)], window)]
            assert len(match) == 1
            first, last = match[0], match[0] + len(window) - 1
            assert data.start[first] == data.start[last] and data.task[first] == data.task[samples[0]]
            # ... that neither contains nor immediately precedes any sample of its group
            assert not np.any((samples >= first) & (samples <= last + 1))
            seen.append(samples)
    seen = np.concatenate(seen)
    assert len(seen) == len(set(seen.tolist())) and len(seen) > 0.7 * data.size  # an epoch: each at most once


def test_task_groups_are_shuffled_or_walk_tasks_in_turn(data):
    def group_tasks(mix):
        return [int(b["task"][b["group"] == g][0]) for b in _epoch(data, mix_tasks=mix)
                for g in range(len(b["window"]))]

    walked = group_tasks(False)
    assert walked == sorted(walked)
    assert group_tasks(True) != sorted(group_tasks(True))


def test_trailing_context_pairs_each_sample_with_its_own_window(data):
    batch = next(data.batches(32, np.random.default_rng(0), length=H, context="trailing"))
    assert batch["group"].tolist() == list(range(32))
    assert batch["window"].shape == (32, H, data.spec.transition_dim)


def test_memory_per_transition_does_not_depend_on_h(data):
    before = {k: v.nbytes for k, v in vars(data).items() if isinstance(v, np.ndarray)}
    for length in (2, 50):
        list(data.batches(24, np.random.default_rng(0), length=length, context="task", groups=3))
    assert before == {k: v.nbytes for k, v in vars(data).items() if isinstance(v, np.ndarray)}


def test_unknown_context_is_rejected(data):
    with pytest.raises(ValueError, match="'trailing' or 'task'"):
        next(data.batches(8, np.random.default_rng(0), length=H, context="window"))


def test_task_snr_is_between_over_within_task_spread():
    z = np.array([[0.0], [2.0], [10.0], [12.0]])
    assert task_snr(z, np.array([0, 0, 1, 1])) == pytest.approx(5.0)


def test_diagnose_names_a_run_without_checkpoint(tmp_path, capsys):
    assert main([str(tmp_path / "missing")]) != 0
    err = capsys.readouterr().err.strip()
    assert err.startswith("diagnose: error:") and len(err.splitlines()) == 1
