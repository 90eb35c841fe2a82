"""``hapticrig sweep`` on Dask: a real scheduler and workers, the local default,
resume after an interruption, and failing points recorded, not fatal."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
from conftest import dask_processes, limits_in_process

from hapticrig import cli
from hapticrig.sweep import load_spec, read_results, run_sweep

pytest.importorskip("distributed")
pytest.importorskip("pyarrow")

# 4 points; (c, delta) = (0.05, 25 um) and (0.1, 50 um) have the same c/delta, so with
# the same m and T they are one normalized design: 3 searches.
SPEC = """
[device]
m = 0.25
b = 0.5
c = [0.05, 0.1]
delta = [2.5e-5, 5e-5]
T = 1e-3
td = 2e-3
[compute]
regions = ["A1", "B1"]
orders = [1]
search = "paper"
chunk_designs = 1
"""


def _write(tmp_path: Path, text: str, name: str = "spec.toml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def _rows(out: Path) -> list[dict]:
    return read_results(out).to_pylist()


def _nan_as_none(rows: list[dict]) -> list[dict]:
    return [
        {k: (None if isinstance(v, float) and math.isnan(v) else v) for k, v in r.items()}
        for r in rows
    ]


def _same(a: float | None, b: float | None, rel: float) -> bool:
    if a is None or b is None or (isinstance(a, float) and math.isnan(a)):
        return (a is None or math.isnan(a)) and b is None
    return math.isclose(a, b, rel_tol=rel, abs_tol=0.0)


def _check_against_limits(capsys, rows: list[dict], spec) -> None:
    """Every row equals `hapticrig limits` at its own point: exactly where the row was
    searched, to 1e-9 where it was rescaled from its normalized design."""
    cache: dict[tuple, dict] = {}
    for row in rows:
        key = tuple(row[k] for k in ("m", "b", "c", "delta", "T", "td"))
        if key not in cache:
            cache[key] = limits_in_process(capsys, row, spec.compute)
        ref = cache[key][row["region"]]
        rel = 0.0 if row["computed"] else 1e-9
        assert _same(row["K_max"], ref["K_max"], rel), (row, ref)
        assert _same(row["B"], ref["B"], max(rel, 1e-12)), (row, ref)
        assert _same(row["f0"], ref["f0"], max(rel, 1e-12)), (row, ref)
        assert row["n"] == ref["n"] and row["binding"] == ref["binding"], (row, ref)
        # the proven gap is relative: the same at every point of a normalized design
        assert _same(row["certified_gap"], ref.get("certified_gap"), 1e-12), (row, ref)
        assert row["error"] is None


def test_sweep_on_a_running_dask_cluster_matches_limits_and_resumes(tmp_path, capsys):
    """A sweep submitted to `dask scheduler` + two `dask worker` processes gives, for
    every (point, region), the stiffest gains `hapticrig limits` computes in-process;
    the point sharing c/delta with another is searched once and rescaled; an
    interrupted sweep keeps its finished chunks and a rerun computes only the rest."""
    spec_path = _write(tmp_path, SPEC)
    spec = load_spec(spec_path)
    with dask_processes(tmp_path) as address:
        out = tmp_path / "full"
        rc = cli.main(["sweep", str(spec_path), "--out", str(out), "--scheduler", address])
        assert rc == 0
        meta = json.loads((out / "sweep.json").read_text())
        assert meta["workers"] == 2 and meta["scheduler"] == address
        assert meta["dedup"] == {
            "points": 4,
            "searches_needed": 3,
            "searches_saved": 1,
            "saved_fraction": 0.25,
            "ranges": "physical",
        }
        assert meta["searches_done_total"] == 3
        rows = _rows(out)
        assert len(rows) == 4 * 2 and sum(r["computed"] for r in rows) == 3 * 2
        assert sorted({r["point"] for r in rows}) == list(range(4))
        assert {p.name for p in (out / "atlas").iterdir()} == {"K_max_A1.png", "K_max_B1.png"}
        _check_against_limits(capsys, rows, spec)

        # interrupt after the first finished chunk, then resume in the same directory
        part = tmp_path / "part"
        seen = []

        def stop_after_one(result: dict) -> None:
            seen.append(result["index"])
            raise KeyboardInterrupt

        with pytest.raises(KeyboardInterrupt):
            run_sweep(spec, part, scheduler=address, progress=False, on_chunk=stop_after_one)
        kept = sorted(p.name for p in (part / "chunks").glob("*.parquet"))
        assert kept == [f"chunk-{seen[0]:06d}.parquet"]
        assert not (part / "results.parquet").exists()
        s = run_sweep(spec, part, scheduler=address, progress=False)
        assert (s.chunks_skipped, s.chunks_run, s.n_chunks) == (1, 2, 3)
        assert _nan_as_none(_rows(part)) == _nan_as_none(rows)
        # everything done: a third run starts no task at all
        s = run_sweep(spec, part, scheduler=address, progress=False, atlas=False)
        assert (s.chunks_skipped, s.chunks_run) == (3, 0)
        meta = json.loads((part / "sweep.json").read_text())
        assert [r["chunks_run"] for r in meta["previous_runs"]] == [2]
        assert meta["searches_done_total"] == 3  # every chunk's record is kept with it


def test_local_default_cluster_records_a_failing_point_and_goes_on(tmp_path, capsys):
    """Without --scheduler the sweep starts its own local cluster. A design point whose
    delay is not a whole number of samples (td = 1 ms at T = 0.4 ms) cannot be
    analysed: its rows carry the analysis' error, sweep.json lists it, and the other
    point is still computed and equals `hapticrig limits`."""
    spec_path = _write(
        tmp_path,
        """
[device]
m = 0.25
b = 0.5
c = 0.1
delta = 5e-5
T = [1e-3, 4e-4]
td = 1e-3
[compute]
regions = ["B1"]
orders = [1]
search = "paper"
""",
    )
    out = tmp_path / "out"
    assert cli.main(["sweep", str(spec_path), "--out", str(out), "--no-progress"]) == 0
    printed = capsys.readouterr().out
    assert "2 points" in printed and "1 rows with errors" in printed
    rows = _rows(out)
    good, bad = rows
    assert bad["T"] == 4e-4 and math.isnan(bad["K_max"])
    assert "td = 0.001 s is not a whole number of samples of T = 0.0004 s" in bad["error"]
    meta = json.loads((out / "sweep.json").read_text())
    assert meta["scheduler"] == "local" and meta["workers"] >= 1
    assert meta["n_failures"] == 1 and meta["failures"][0]["point"] == 1
    assert "not a whole number of samples" in meta["failures"][0]["error"]
    assert set(meta["versions"]) >= {"hapticrig", "dask", "distributed", "pyarrow"}
    _check_against_limits(capsys, [good], load_spec(spec_path))
    assert (out / "atlas" / "K_max_B1.png").stat().st_size > 0
    # hapticrig report --sweep puts the atlas and the sweep's figures in the page
    assert cli.main(["report", "--out", str(tmp_path / "rep"), "--sweep", str(out)]) == 0
    page = (tmp_path / "rep" / "index.html").read_text()
    assert "Design sweep atlas" in page and "2 design points, 2 distinct normalized" in page
    assert "1 failed rows" in page and page.count("<img") == 1
    assert cli.main(["report", "--out", str(tmp_path / "rep2"), "--sweep", str(tmp_path)]) == 2
    assert "is not a sweep directory (no sweep.json)" in capsys.readouterr().err


def test_an_output_directory_of_another_spec_is_refused(tmp_path, capsys):
    """Resuming into a directory that holds another spec's chunks would mix two sweeps:
    refused before any work, naming both digests and the fix."""
    a = _write(tmp_path, SPEC, "a.toml")
    out = tmp_path / "out"
    out.mkdir()
    (out / "plan.json").write_text(json.dumps({"spec_sha256": "0" * 64, "chunk_designs": 1}))
    assert cli.main(["sweep", str(a), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "holds a sweep of a different spec" in err and "use another --out" in err


def test_command_line_errors_name_the_value(tmp_path, capsys):
    """Bad command-line values are refused with the value and the fix."""
    a = _write(tmp_path, SPEC)
    assert cli.main(["sweep", str(a), "--out", str(tmp_path / "o"), "--workers", "0"]) == 2
    assert "--workers must be at least 1, got 0" in capsys.readouterr().err
    rc = cli.main(["sweep", str(a), "--out", "o", "--workers", "2", "--scheduler", "tcp://x:1"])
    assert rc == 2 and "give one of them" in capsys.readouterr().err
    assert cli.main(["sweep", str(tmp_path / "none.toml"), "--out", "o"]) == 2
    assert "none.toml' does not exist" in capsys.readouterr().err


def test_an_unreachable_scheduler_is_named_with_the_fix(tmp_path):
    """Nothing listens on the address: the error names it and how to start a cluster."""
    import socket

    with socket.socket() as s:  # a free port on loopback, closed again: nobody listens
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    spec = load_spec(_write(tmp_path, SPEC))
    address = f"tcp://127.0.0.1:{port}"
    with pytest.raises(ValueError) as err:
        run_sweep(spec, tmp_path / "o", scheduler=address, progress=False, timeout_s=2.0)
    assert f"cannot reach the Dask scheduler at '{address}'" in str(err.value)
    assert "`dask scheduler`" in str(err.value)


def test_help_shows_examples_and_the_spec(capsys):
    with pytest.raises(SystemExit):
        cli.main(["sweep", "--help"])
    text = capsys.readouterr().out
    assert "--scheduler tcp://HOST:8786" in text and "Rerunning with the same --out resumes" in text
    assert "[normalized]" in text and 'search = "continuous"' in text
