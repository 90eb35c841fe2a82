"""results.json as typed objects (python/hapticrig/report/results.py): written and read
back equal, NaN written as null, and malformed files refused naming the file and field."""

from __future__ import annotations

import json
import math

import pytest

from hapticrig.report import (
    DemoResults,
    Fig20,
    Fig20Row,
    LoopRun,
    ResultsError,
    load_results,
)


def _results() -> DemoResults:
    res = DemoResults(
        device="sim://phantom",
        quick=True,
        started_utc="2026-01-01T00:00:00Z",
        version="0.1.0",
        fig20_settings={"B": [0.5], "f0": [30.0], "n": [2], "td_s": 0.005},
    )
    res.step("validate fig20")
    res.fig20 = Fig20("sim://phantom?td=0.005", 1.0, "note")
    res.fig20.rows.append(
        Fig20Row(0.5, 30.0, 2, 2, 412.0, [410.0, 414.0], 9, 400.0, 420.0, None, 0.03)
    )
    res.loop_run = LoopRun("sim://phantom", "run.hrlog", "completed", "", 10000, 0)
    return res


def test_results_round_trip_through_the_file_unchanged(tmp_path) -> None:
    res = _results()
    path = res.save(tmp_path / "results.json")
    back = load_results(path)
    assert back == res
    assert back.directory == tmp_path.resolve()
    row = back.fig20.rows[0]
    # the parts unpack like tuples, in field order
    B, f0, n, *_ = row
    assert (B, f0, n) == (0.5, 30.0, 2)
    assert back.fig20.max_abs_error == pytest.approx(0.03)
    assert back.identification is None and back.steps == ["validate fig20"]


def test_non_finite_values_are_written_as_null(tmp_path) -> None:
    res = _results()
    res.wall_s = math.nan
    res.fig20.rows[0] = res.fig20.rows[0].__class__(
        *(math.inf if i == 4 else v for i, v in enumerate(res.fig20.rows[0]))
    )
    text = res.save(tmp_path / "r.json").read_text()
    data = json.loads(text)  # standard JSON: no NaN/Infinity tokens
    assert "NaN" not in text and "Infinity" not in text
    assert data["wall_s"] is None and data["fig20"]["rows"][0]["measured_K_max"] is None


def test_malformed_results_are_refused_naming_the_file_and_the_field(tmp_path) -> None:
    path = _results().save(tmp_path / "results.json")
    data = json.loads(path.read_text())
    del data["fig20"]["rows"][0]["measured_K_max"]
    path.write_text(json.dumps(data))
    with pytest.raises(ResultsError, match=r"results.json: results.fig20.rows\[0\] lacks "):
        load_results(path)
    data["fig20"]["rows"] = [3]
    path.write_text(json.dumps(data))
    with pytest.raises(ResultsError, match=r"rows\[0\] must be an object, got int"):
        load_results(path)
    path.write_text("{not json")
    with pytest.raises(ResultsError, match="results.json: not valid JSON"):
        load_results(path)
    path.write_text('{"schema": "other"}')
    with pytest.raises(
        ResultsError, match="schema must be 'hapticrig.demo_results/2', got 'other'"
    ):
        load_results(path)
    with pytest.raises(FileNotFoundError, match="run `hapticrig demo` first"):
        load_results(tmp_path / "missing.json")
