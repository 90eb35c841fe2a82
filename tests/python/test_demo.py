"""The demo end to end (quick subset): identified-model predictions against the
simulated device, the exported B1 gains under impulses, and the report in Chromium."""

from __future__ import annotations

import importlib.util
import json
import math
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from hapticrig.demo import run_demo
from hapticrig.report import load_results

ROOT = Path(__file__).resolve().parents[2]


def dump_dom(index: Path) -> str:
    """tests/python/report/test_page.py's headless-Chromium loader, imported by path."""
    spec = importlib.util.spec_from_file_location(
        "hapticrig_test_page", Path(__file__).parent / "report" / "test_page.py"
    )
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.dump_dom(index)


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    out = tmp_path_factory.mktemp("demo")
    result = run_demo(out, quick=True, progress=False)
    return result, load_results(result.results)


def test_identified_prediction_matches_the_measured_fig20_boundary_within_10_percent(demo):
    # The friction-corrected boundary of Inequality (21), evaluated on the model
    # identified from noisy chirp trials (not the truth), predicts the K_max the
    # stability ramp measures on sim://phantom?td=0.005 at every setting.
    _, data = demo
    rows = data.fig20.rows
    assert {r.B for r in rows} == {0.0, 0.5, 1.0}
    assert {(r.f0, r.n) for r in rows} == {(30.0, 2), (100.0, 2)}
    for r in rows:
        assert abs(r.measured_K_max / r.predicted_identified_friction - 1) < 0.10, r
    # B = 0 has no filter: one measurement stands for every (f0, n)
    zero = [r for r in rows if r.B == 0.0]
    assert len({r.measured_K_max for r in zero}) == 1 and zero[0].simulated_n == 0
    # the identified model is not the truth
    ident = data.identification.model
    assert ident["b_Ns_per_m"] != data.identification.truth["b_Ns_per_m"]
    assert ident["m_std_kg"] > 0


def test_exported_b1_gains_survive_10_s_of_impulses_and_1p3x_is_refused(demo):
    result, data = demo
    ir = data.impulse_run
    assert ir.t[-1] == pytest.approx(10.0, abs=0.02)
    assert len(ir.decay_ratios) == 5
    assert not ir.unstable and not ir.limit_cycle, ir.cycle_reasons
    assert max(ir.decay_ratios) < 0.5
    # the same gains on the real-time loop (lockstep) after an impulse: all deadlines
    # done, the velocity brake never engaged, and every tick logged
    loop = data.loop_run
    assert loop.reason == "completed" and loop.ticks == 10000
    assert loop.brake_ticks == 0
    assert (result.out_dir / loop.log).stat().st_size > 0
    g = data.gains
    assert g.inside.inside, g.inside.violations
    assert g.recommended.K_N_per_m <= g.inside.limit_K_N_per_m
    assert not g.over_1p3.inside
    assert "exceeds the envelope's limit" in g.over_1p3.violations[0]
    env = json.loads(result.gains.read_text())
    assert env["recommended"]["region"] == "B1" and env["margin"] == 0.8


def test_fig21_malicious_onsets_match_eq52_from_the_identified_model(demo):
    _, data = demo
    for r in data.fig21.malicious:
        assert abs(r.relative_error) < 0.10, r
    assert len(data.fig21.uncoupled[0].F_a) > 100


def test_results_file_records_the_package_version_and_reads_back_equal(demo):
    # results.json is written from the typed objects and read back into equal ones
    from hapticrig import __version__

    result, data = demo
    assert data.version == __version__ and data.status == "complete"
    assert data.steps == [
        "identify",
        "predict",
        "validate fig20",
        "validate fig21",
        "export gains",
        "impulse run",
    ]
    # the stiffest gains of A1 <= B1 <= B2 from the identified model (Table I's order)
    st = data.prediction.regions
    assert set(st) == {"A1", "B1", "B2"}
    assert 0 < st["A1"].K_max <= st["B1"].K_max <= st["B2"].K_max
    again = load_results(result.results)
    assert again == data and again.directory == result.out_dir.resolve()


def test_report_opens_in_chromium_with_every_image_and_the_tables(demo, tmp_path):
    result, _ = demo
    dom = dump_dom(result.report)
    loaded = re.search(r'data-images-loaded="(\d+)/(\d+)"', dom)
    assert loaded and loaded.group(1) == loaded.group(2) and int(loaded.group(2)) >= 6
    for caption in (
        "Identified model",
        "Fig. 20 agreement",
        "Recommended (exported) gains",
        "Fig. 21 malicious-touch onsets",
        "Stiffest gains",
    ):
        assert f"<caption>{caption}</caption>" in dom
    # the report can be regenerated from results.json alone
    from hapticrig.cli import main

    assert main(["report", "--out", str(tmp_path / "again"), "--results", str(result.results)]) == 0
    assert (tmp_path / "again" / "index.html").is_file()
    assert len(list((tmp_path / "again" / "figures").glob("*.png"))) == int(loaded.group(2))


def test_ctrl_c_keeps_partial_results_and_names_the_step(tmp_path) -> None:
    out = tmp_path / "interrupted"
    env = dict(os.environ)
    proc = subprocess.Popen(
        [sys.executable, "-m", "hapticrig.cli", "demo", "--quick", "--quiet", "--out", str(out)],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    # Interrupt once the identification is recorded and the Fig. 20 step runs
    # (seconds here, minutes on the sanitizer build: the wait is generous, the
    # interrupt itself must be prompt, within a Ceres iteration or a tick).
    deadline = time.monotonic() + 600
    results = out / "results.json"
    while "validate fig20" not in (results.read_text() if results.is_file() else ""):
        assert proc.poll() is None, f"demo ended before Fig. 20: {proc.communicate()[1]}"
        assert time.monotonic() < deadline, "demo did not reach Fig. 20 in 600 s"
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "interrupted; force zeroed; partial results in" in err
    data = json.loads(results.read_text())
    assert data["status"].startswith("interrupted during")
    assert data["identification"]["model"]["m_kg"] == pytest.approx(0.094, rel=0.1)
    assert (out / "report" / "index.html").is_file()
    assert not math.isnan(data["wall_s"])
