"""``hapticrig report`` from a model and an envelope, opened in headless Chromium."""

from __future__ import annotations

import importlib.util
import re
from pathlib import Path

import pytest

from hapticrig.cli import main

ROOT = Path(__file__).resolve().parents[3]


def dump_dom(index: Path) -> str:
    """tests/python/report/test_page.py's headless-Chromium loader, imported by path."""
    spec = importlib.util.spec_from_file_location(
        "hapticrig_test_page", Path(__file__).resolve().parents[1] / "report" / "test_page.py"
    )
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.dump_dom(index)


def test_model_and_gains_report_loads_every_image(tmp_path, capsys) -> None:
    gains = tmp_path / "gains.json"
    assert (
        main(
            [
                "export-gains",
                "--model",
                "phantom",
                "--td",
                "0.005",
                "--orders",
                "2",
                "--out",
                str(gains),
            ]
        )
        == 0
    )
    model = ROOT / "calibration" / "phantom" / "model.json"
    capsys.readouterr()
    assert (
        main(["report", "--out", str(tmp_path / "r"), "--model", str(model), "--gains", str(gains)])
        == 0
    )
    index = Path(capsys.readouterr().out.strip())
    dom = dump_dom(index)
    m = re.search(r'data-images-loaded="(\d+)/(\d+)"', dom)
    assert m and m.group(1) == m.group(2) == "2"
    assert "<caption>Identified model</caption>" in dom
    assert "<caption>Recommended (exported) gains</caption>" in dom


def test_errors_name_the_problem_and_the_fix(tmp_path, capsys) -> None:
    assert main(["report", "--out", str(tmp_path)]) == 2
    assert "nothing to report: give --results FILE" in capsys.readouterr().err
    bad = tmp_path / "r.json"
    bad.write_text('{"schema": "other"}')
    assert main(["report", "--out", str(tmp_path), "--results", str(bad)]) == 2
    assert "schema must be 'hapticrig.demo_results/2', got 'other'" in capsys.readouterr().err
    assert main(["report", "--out", str(tmp_path), "--results", str(tmp_path / "no.json")]) == 2
    assert "run `hapticrig demo` first" in capsys.readouterr().err


def test_help_shows_examples(capsys) -> None:
    with pytest.raises(SystemExit):
        main(["report", "--help"])
    assert "examples:" in capsys.readouterr().out
