"""``hapticrig run`` end to end on the simulated device: a 10 s host-paced run logs
every tick, the envelope refuses gains past the stability limit, --unsafe lets the
instability detector stop the run with force zero, Ctrl-C closes the log, and the
wall and an LTI law run on the same loop with the same log and safety monitor."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from hapticrig.analysis import uncoupled_k_max
from hapticrig.cli import main
from hapticrig.envelope import build_envelope, save_envelope
from hapticrig.logfile import info, load
from hapticrig.model import load_model

GAINS = {"B": 0.5, "f0": 100.0, "n": 2}


@pytest.fixture(scope="module")
def frictionless(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, float]:
    """The Phantom model without Coulomb friction (whose amplitude-dependent damping
    the linear boundary leaves out), its envelope, and its K_max for GAINS [N/m]."""
    d = tmp_path_factory.mktemp("frictionless")
    model = load_model("phantom").to_dict()
    model["c_N"] = 0.0
    model["name"] = "phantom-frictionless"
    model_path = d / "model.json"
    model_path.write_text(json.dumps(model))
    env = build_envelope(
        model,
        [(2, (90.0, 110.0), (0.4, 0.6))],
        k_max=lambda m, B, f0, n: uncoupled_k_max(load_model(str(model_path)), B, f0, n),
        margin=0.8,
    )
    env_path = d / "gains.json"
    save_envelope(env, env_path)
    k_max = uncoupled_k_max(load_model(str(model_path)), GAINS["B"], GAINS["f0"], GAINS["n"])
    return model_path, env_path, k_max


def test_ten_second_1khz_run_logs_every_tick_and_prints_statistics(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    log = tmp_path / "run.hrlog"
    argv = [
        "run",
        "--device",
        "sim://phantom?x0=0.002",
        "--K",
        "500",
        "--B",
        "0.5",
        "--f0",
        "100",
        "--n",
        "2",
        "--duration",
        "10",
        "--rate",
        "1000",
        "--clock",
        "host",
        "--log",
        str(log),
    ]
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert "run completed" in out and "p99.9" in out and "jitter histogram" in out
    li = info(log)
    assert li.records + li.overruns == 10_000  # every deadline: a tick or a counted overrun
    assert li.dropped == 0 and li.corrupt == 0
    summary = load(log).summary
    assert summary["ticks"] == li.records
    assert summary["statistics"]["period"]["count"] == li.records - 1
    ticks = load(log).records["tick"].astype(np.int64)
    assert np.sum(np.diff(ticks) - 1) + (9_999 - ticks[-1]) == li.overruns


def test_gains_past_the_stability_limit_are_refused_naming_the_limit(
    frictionless: tuple[Path, Path, float], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    model_path, env_path, k_max = frictionless
    log = tmp_path / "refused.hrlog"
    argv = [
        "run",
        "--device",
        f"sim://{model_path}?x0=0.002",
        "--K",
        f"{1.3 * k_max}",
        "--B",
        "0.5",
        "--f0",
        "100",
        "--n",
        "2",
        "--duration",
        "2",
        "--log",
        str(log),
        "--gains",
        str(env_path),
    ]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert (
        f"hapticrig run: error: gains refused by {env_path}: K = {1.3 * k_max:.6g} N/m "
        "exceeds the envelope's limit" in err
    )
    assert "(pass --unsafe to run anyway)" in err
    assert not log.exists()  # refused before the first tick


def test_unsafe_run_past_the_limit_is_stopped_by_the_instability_detector(
    frictionless: tuple[Path, Path, float], tmp_path: Path, capfd: pytest.CaptureFixture[str]
) -> None:
    """1.3 K_max: closed-loop poles outside the unit circle, the oscillation grows
    (x1.6 in 0.5 s here) until the detector zeroes the force and ends the run."""
    model_path, env_path, k_max = frictionless
    log = tmp_path / "unsafe.hrlog"
    argv = [
        "run",
        "--device",
        f"sim://{model_path}?x0=0.002",
        "--K",
        f"{1.3 * k_max}",
        "--B",
        "0.5",
        "--f0",
        "100",
        "--n",
        "2",
        "--duration",
        "5",
        "--log",
        str(log),
        "--gains",
        str(env_path),
        "--unsafe",
    ]
    assert main(argv) == 1
    err = capfd.readouterr().err  # the loop (C++) prints the warning
    assert "warning: --unsafe: running outside the envelope: K = " in err
    assert "hapticrig run: stopped: instability detector: force oscillation grew" in err
    lf = load(log)
    assert lf.summary["reason"] == "instability" and lf.summary["force_zeroed"] is True
    assert lf.header["envelope"]["unsafe"] is True and lf.header["envelope"]["inside"] is False
    # The loop's own check, in the header before the first tick and in the summary.
    assert lf.header["gains"]["unsafe"] is True and lf.header["gains"]["check"]["inside"] is False
    assert "exceeds the envelope's limit" in lf.header["gains"]["check"]["violations"][0]
    assert lf.summary["gains"]["unsafe"] is True
    last = lf.records[-1]
    assert last["force_command_N"] == 0.0 and last["flags"] & lf.header["flags"]["instability"]
    assert lf.records.size < 5000
    # It was a growing oscillation: the first 100 ms swing less than the last 100 ms.
    f = lf.records["force_law_N"]
    assert np.ptp(f[-100:]) > 1.25 * np.ptp(f[100:200])


def test_the_loop_refuses_the_gains_without_the_python_check(
    frictionless: tuple[Path, Path, float],
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    """--gains goes through the C++ check: with the Python before_run check replaced
    by one that checks nothing, the loop still refuses 1.3 K_max before any tick."""
    from hapticrig.commands import run as run_command

    model_path, env_path, k_max = frictionless
    monkeypatch.setattr(run_command, "envelope_guard", lambda *a, **k: lambda d: {})
    log = tmp_path / "refused.hrlog"
    argv = ["run", "--device", f"sim://{model_path}?x0=0.002", "--K", f"{1.3 * k_max}"]
    argv += ["--B", "0.5", "--f0", "100", "--n", "2", "--duration", "1", "--log", str(log)]
    assert main([*argv, "--gains", str(env_path)]) == 2
    err = capsys.readouterr().err
    assert f"gains refused by {env_path}: K = {1.3 * k_max:.6g} N/m exceeds" in err
    assert not log.exists()


def test_a_scheduled_gain_change_past_the_limit_is_refused_and_the_last_gains_stay(
    frictionless: tuple[Path, Path, float], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """K = 0.5 K_max; at 0.5 s the schedule asks 1.3 K_max (outside: refused, the
    loop keeps 0.5 K_max and stays stable), at 1.0 s 0.6 K_max (inside: applied)."""
    model_path, env_path, k_max = frictionless
    schedule = tmp_path / "steps.toml"
    schedule.write_text(
        f"[[steps]]\nt_s = 0.5\nK_N_per_m = {1.3 * k_max}\n\n"
        f"[[steps]]\nt_s = 1.0\nK_N_per_m = {0.6 * k_max}\n"
    )
    log = tmp_path / "steps.hrlog"
    argv = ["run", "--device", f"sim://{model_path}?x0=0.002", "--K", f"{0.5 * k_max}"]
    argv += ["--B", "0.5", "--f0", "100", "--n", "2", "--duration", "1.5", "--log", str(log)]
    assert main([*argv, "--gains", str(env_path), "--gain-schedule", str(schedule)]) == 0
    out = capsys.readouterr().out
    assert "changes applied 1, refused 1" in out, out
    lf = load(log)
    assert lf.summary["reason"] == "completed"
    assert lf.summary["gain_changes_refused"] == 1 and lf.summary["gain_changes_applied"] == 1
    flags = lf.records["flags"]
    ticks = lf.records["tick"]
    assert ticks[(flags & lf.header["flags"]["gain_refused"]) != 0].tolist() == [500]
    assert ticks[(flags & lf.header["flags"]["gain_changed"]) != 0].tolist() == [1000]
    refused, applied = lf.summary["gains"]["events"]
    assert not refused["applied"] and "exceeds the envelope's limit" in refused["message"]
    assert applied["applied"] and lf.summary["gains"]["final_gains"]["K_N_per_m"] == pytest.approx(
        0.6 * k_max
    )


def test_sigint_zeroes_force_and_closes_the_log(tmp_path: Path) -> None:
    log = tmp_path / "int.hrlog"
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(p for p in sys.path if p))
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "hapticrig.cli",
            "run",
            "--device",
            "sim://phantom?x0=0.002",
            "--K",
            "300",
            "--duration",
            "30",
            "--clock",
            "host",
            "--log",
            str(log),
        ],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline and not (log.exists() and log.stat().st_size > 70000):
        time.sleep(0.02)
    time.sleep(0.3)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=20)
    assert proc.returncode == 130, err
    assert "interrupted; force zeroed, log closed" in err
    assert "run interrupted: interrupted by signal 2" in out
    lf = load(log)
    assert lf.summary["reason"] == "interrupted" and lf.summary["force_zeroed"] is True
    assert lf.summary["records"] == lf.records.size


def test_rate_that_does_not_match_the_simulation_is_refused(
    capsys: pytest.CaptureFixture[str],
) -> None:
    assert main(["run", "--K", "100", "--rate", "2000", "--duration", "0.1"]) == 2
    err = capsys.readouterr().err
    assert "rate 2000 Hz does not match the simulated device's period T = 0.001 s" in err
    assert "sim://phantom?T=0.0005" in err


def test_lockstep_is_the_simulators_own_clock(tmp_path: Path) -> None:
    log = tmp_path / "lockstep.hrlog"
    argv = ["run", "--device", "sim://phantom?x0=0.002", "--K", "500", "--duration", "10"]
    assert main([*argv, "--log", str(log)]) == 0
    lf = load(log)
    assert lf.header["loop"]["clock"] == "lockstep" and lf.records.size == 10_000


def test_wall_runs_logged_with_the_safety_monitor(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A 0.5 N push into a wall at 1 mm with K = 500 N/m: at rest 1 mm past it."""
    log = tmp_path / "wall.hrlog"
    argv = ["run", "--law", "wall", "--K", "500", "--B", "2", "--f0", "50", "--n", "1"]
    argv += ["--wall-position", "0.001", "--device", "sim://phantom?c=0&delta=0&F_ext=0.5"]
    argv += ["--duration", "3", "--max-force", "4", "--log", str(log)]
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert "law: wall K=500 N/m B=2 Ns/m f0=50 Hz n=1 wall at 0.001 m on sim://phantom" in out
    lf = load(log)
    assert lf.header["law"]["name"] == "wall" and lf.header["law"]["wall_position_m"] == 0.001
    assert lf.header["loop"]["safety"]["enabled"] is True
    assert lf.header["loop"]["safety"]["max_force_N"] == 4.0
    assert lf.records["x_hat_m"][-1] == pytest.approx(0.001 + 0.5 / 500, rel=1e-3)


def test_lti_law_from_a_file_runs_logged(tmp_path: Path) -> None:
    """Q(z) = 400 (1 - 0.5 z^-1) / (1 - 0.5 z^-1) is the spring K = 400 N/m."""
    law = tmp_path / "law.json"
    law.write_text(json.dumps({"num": [400.0, -200.0], "den": [1.0, -0.5]}))
    log = tmp_path / "lti.hrlog"
    argv = ["run", "--law", f"lti:{law}", "--device", "sim://phantom?b=2&c=0&delta=0&F_ext=0.4"]
    assert main([*argv, "--duration", "3", "--log", str(log)]) == 0
    lf = load(log)
    assert lf.header["law"]["name"] == "lti"
    assert lf.header["law"]["sections"] == [{"num": [400.0, -200.0], "den": [1.0, -0.5]}]
    assert lf.records["x_hat_m"][-1] == pytest.approx(0.4 / 400, rel=1e-3)


def test_law_flags_that_do_not_fit_the_law_are_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    law = tmp_path / "law.json"
    law.write_text(json.dumps({"num": [400.0], "den": [1.0]}))
    assert main(["run", "--law", f"lti:{law}", "--K", "5"]) == 2
    assert "an LTI law takes its Q(z) from the file (num, den); drop --K" in capsys.readouterr().err
    assert main(["run", "--law", "wall"]) == 2
    assert "--law wall needs --K (virtual stiffness [N/m])" in capsys.readouterr().err
    assert main(["run", "--K", "5", "--wall-position", "0.01"]) == 2
    assert "--wall-position is a wall's parameter; add --law wall" in capsys.readouterr().err
    assert main(["run", "--law", "spring", "--K", "5"]) == 2
    assert "law 'spring' is not understood; use spring-damper, wall" in capsys.readouterr().err


def test_gains_bound_to_a_model_file_refuse_another_named_model(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """--gains checks the model named with #model= against the file the envelope was
    exported from: the same file runs, a re-identified one (another t_d) is refused."""
    from hapticrig.envelope import model_file_hash, model_hash

    phantom = Path(__file__).resolve().parents[3] / "calibration/phantom/model.json"
    data = json.loads(phantom.read_text())
    envelope = {
        "schema": "hapticrig.gains_envelope/1",
        "device_model": data,
        "model_hash": model_hash(data),
        "model_file": {"path": str(phantom), "hash": model_file_hash(phantom)},
        "criterion": "uncoupled stability (Eq. 22)",
        "margin": 0.8,
        "regions": [
            {
                "name": "n1",
                "n": 1,
                "f0_Hz": [20.0, 100.0],
                "B_Ns_per_m": [0.0, 1.0],
                "K_N_per_m": [0.0, 300.0],
            }  # fmt: skip
        ],
    }
    gains = tmp_path / "gains.json"
    gains.write_text(json.dumps(envelope))
    argv = ["run", "--K", "100", "--B", "0.2", "--f0", "50", "--n", "1", "--duration", "0.05"]
    assert main([*argv, "--device", f"sim://phantom#model={phantom}", "--gains", str(gains)]) == 0
    capsys.readouterr()
    other = tmp_path / "reidentified.json"
    other.write_text(json.dumps(dict(data, td_s=0.005)))
    assert main([*argv, "--device", f"sim://phantom#model={other}", "--gains", str(gains)]) == 2
    err = capsys.readouterr().err
    assert f"gains refused by {gains}: the envelope was exported from model file" in err
    assert "is another file or was re-identified" in err
