"""Progress bar (python/hapticrig/progress.py)."""

from __future__ import annotations

import io

import pytest

from hapticrig.progress import Progress


def test_log_stream_gets_start_and_final_line_with_counts() -> None:
    out = io.StringIO()
    with Progress("identify: trial", total=4, stream=out) as bar:
        for _ in range(4):
            bar.advance()
    lines = out.getvalue().splitlines()
    assert lines[0] == "identify: trial: 0/4"
    assert lines[-1].startswith("identify: trial: done 4/4 in ")


def test_interrupted_step_says_stopped_and_how_far() -> None:
    out = io.StringIO()
    with pytest.raises(KeyboardInterrupt), Progress("validate", total=3, stream=out) as bar:
        bar.advance()
        raise KeyboardInterrupt
    assert out.getvalue().splitlines()[-1].startswith("validate: stopped 1/3")


def test_negative_total_is_refused() -> None:
    with pytest.raises(ValueError, match="progress total must be >= 0, got -1"):
        Progress("x", total=-1)
