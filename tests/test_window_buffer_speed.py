"""The window buffer speed comparison loads another sequences.py beside this one and refuses differing batches."""

from __future__ import annotations

from pathlib import Path

import pytest
from conftest import load_benchmark

import metazoo.sequences as current


@pytest.fixture(scope="module")
def speed():
    return load_benchmark("window_buffer_speed")


def test_the_same_code_loaded_twice_samples_the_same_batches(speed, capsys):
    other = speed.load_module(current.__file__)
    assert other.WindowReplayBuffer is not current.WindowReplayBuffer
    speed.buffer_alone(other, rounds=1, calls=2, steps=400)
    out = capsys.readouterr().out
    assert "share_rows=True" in out and "share_rows=False" in out


def test_another_code_that_samples_differently_is_refused(speed, tmp_path: Path):
    changed = tmp_path / "sequences.py"
    source = Path(current.__file__).read_text()
    marker = "        return store.take(flat, axis=0)\n"
    assert marker in source
    changed.write_text(source.replace(marker, "        return store.take(flat, axis=0) + 1.0\n"))
    with pytest.raises(SystemExit, match="different batches"):
        speed.buffer_alone(speed.load_module(str(changed)), rounds=1, calls=2, steps=400)
