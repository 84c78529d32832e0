"""Progress display: one in-place bar per phase on a terminal, periodic plain lines in a log."""

from __future__ import annotations

import io

from metazoo.progress import Progress


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def _phase(progress: Progress) -> None:
    progress.start("policy", total=1000)
    for done in range(100, 1001, 100):
        progress.update("policy", done, train_return=-12.5)
    progress.message("[eval] 1000 policy steps: moderate -10")
    progress.finish("policy", train_return=-11.0)


def test_a_terminal_gets_one_in_place_bar_with_the_figures():
    stream = _Terminal()
    progress = Progress(stream=stream, interval=0.0)
    assert progress.in_place
    _phase(progress)
    text = stream.getvalue()
    assert "\r" in text  # redrawn in place
    final = text.split("\r")[-1]
    assert "[policy]" in final and "100%" in final and "1000/1000" in final and "train_return -11" in final
    assert "[eval] 1000 policy steps: moderate -10\n" in text
    assert text.count("\n") == 2  # the message and the closed bar: no line per update


def test_a_log_keeps_periodic_plain_lines():
    stream = io.StringIO()
    progress = Progress(stream=stream, interval=3600.0)
    assert not progress.in_place
    _phase(progress)
    lines = stream.getvalue().splitlines()
    assert "\r" not in stream.getvalue()
    assert lines[0].startswith("[policy] 0/1000 steps   0%")
    assert lines[1] == "[eval] 1000 policy steps: moderate -10"
    assert lines[2].startswith("[policy] 1000/1000 steps 100%  train_return -11")
    assert len(lines) == 3  # updates inside the interval print nothing


def test_quiet_progress_prints_only_warnings():
    stream = _Terminal()
    progress = Progress(stream=stream, enabled=False)
    _phase(progress)
    progress.warn("metazoo: warning: something the user must see")
    assert stream.getvalue() == "metazoo: warning: something the user must see\n"
