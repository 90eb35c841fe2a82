"""``hapticrig demo`` and the top-level help: examples, and errors that name the fix."""

from __future__ import annotations

import pytest

from hapticrig.cli import main


def test_top_level_help_lists_the_end_to_end_commands(capsys) -> None:
    with pytest.raises(SystemExit):
        main(["--help"])
    out = capsys.readouterr().out
    assert "examples:" in out and "hapticrig demo " in out
    for cmd in ("demo", "export-gains", "report", "validate"):
        assert cmd in out


@pytest.mark.parametrize("cmd", ["demo", "export-gains", "report", "validate"])
def test_each_command_help_shows_examples(cmd, capsys) -> None:
    with pytest.raises(SystemExit):
        main([cmd, "--help"])
    out = capsys.readouterr().out
    assert "examples:" in out and f"hapticrig {cmd}" in out


def test_bad_trials_and_margin_are_refused_with_the_fix(tmp_path, capsys) -> None:
    assert main(["demo", "--out", str(tmp_path), "--identify-trials", "1"]) == 2
    assert (
        "--identify-trials must be >= 2 for a standard deviation, got 1" in capsys.readouterr().err
    )
    assert main(["demo", "--out", str(tmp_path), "--margin", "0"]) == 2
    assert "--margin must be in (0, 1], got 0.0" in capsys.readouterr().err
