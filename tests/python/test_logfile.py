"""The loop log: one-call numpy load, torn/corrupt record handling, crash safety
under kill -9, ``log info`` and the CSV / MCAP exports."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from hapticrig.cli import main
from hapticrig.control import SpringDamperLaw
from hapticrig.logfile import (
    LogFormatError,
    export_csv,
    info,
    load,
    read_header,
    record_dtype,
)
from hapticrig.loop import LoopOptions, run_law


@pytest.fixture(scope="module")
def short_log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """1 s of the spring-damper on the simulated Phantom, unpaced (lockstep)."""
    path = tmp_path_factory.mktemp("log") / "short.hrlog"
    run = run_law(
        "sim://phantom?x0=0.002",
        lambda period_s: SpringDamperLaw(K=300.0, B=0.5, f0=100.0, n=2, k=0, T=period_s),
        LoopOptions(duration_s=1.0, clock="lockstep"),
        log_path=path,
        keep_records=False,
    )
    assert run.summary.completed, run.summary.message
    return path


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in sys.path if p)
    return env


def test_records_load_in_one_numpy_call_with_units_in_the_header(short_log: Path) -> None:
    log = load(short_log)
    assert log.records.size == 1000  # lockstep: every one of the 1000 ticks
    assert log.corrupt.size == 0 and log.torn_bytes == 0
    h = read_header(short_log)
    units = {f["name"]: f["unit"] for f in h["fields"]}
    assert units["x_hat_m"] == "m" and units["force_command_N"] == "N"
    # the simulated device presents itself as a rig does: a serial, not its model
    assert h["law"]["K_N_per_m"] == 300.0 and h["device"]["serial"].startswith("SIM-")
    assert "model" not in h["device"]
    # The documented one-liner gives the same array.
    raw = np.fromfile(short_log, dtype=record_dtype(h), offset=h["header_bytes"])
    assert raw.tobytes() == log.records.tobytes()
    # The spring pushes back: F = -K x̂ - B v̂, the force opposes the offset at rest.
    r = log.records
    assert np.all(np.diff(r["tick"].astype(np.int64)) == 1)
    assert r["force_command_N"][0] < 0 < r["x_hat_m"][0]


def test_torn_last_record_is_ignored_and_a_damaged_record_is_detected(
    short_log: Path, tmp_path: Path
) -> None:
    torn = tmp_path / "torn.hrlog"
    shutil.copy(short_log, torn)
    with torn.open("ab") as f:
        f.write(b"\x01" * 50)  # a write cut short by a crash
    log = load(torn)
    assert log.records.size == 1000 and log.torn_bytes == 50 and log.corrupt.size == 0
    damaged = tmp_path / "damaged.hrlog"
    data = bytearray(short_log.read_bytes())
    offset = read_header(short_log)["header_bytes"] + 96 * 17 + 35  # inside record 17's x_hat
    data[offset] ^= 0x40
    damaged.write_bytes(bytes(data))
    assert load(damaged).corrupt.tolist() == [17]


def test_not_a_log_is_a_clear_error(tmp_path: Path) -> None:
    bad = tmp_path / "bad.hrlog"
    bad.write_text("hello\n")
    with pytest.raises(LogFormatError, match="is not a hapticrig log"):
        load(bad)


def test_log_info_json_reports_counts_times_overruns_and_drops(
    short_log: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["log", "info", str(short_log), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["records"] == 1000 and out["overruns"] == 0 and out["dropped"] == 0
    assert out["clean"] is True and out["reason"] == "completed"
    assert 0 <= out["first_time_s"] < out["last_time_s"]
    assert main(["log", "info", str(short_log)]) == 0
    text = capsys.readouterr().out
    assert "1000 records" in text and "ended: completed" in text


def test_csv_export_round_trips_every_field(short_log: Path, tmp_path: Path) -> None:
    out = export_csv(short_log, tmp_path / "s.csv")
    table = np.genfromtxt(out, delimiter=",", names=True)
    r = load(short_log).records
    assert table.size == r.size
    for name in r.dtype.names:
        np.testing.assert_array_equal(table[name], r[name].astype(float), err_msg=name)


def test_mcap_export_has_one_message_per_tick_with_the_header(
    short_log: Path, tmp_path: Path
) -> None:
    from mcap.reader import make_reader

    out = tmp_path / "s.mcap"
    assert main(["log", "export", str(short_log), "--format", "mcap", "-o", str(out)]) == 0
    r = load(short_log).records
    with out.open("rb") as f:
        reader = make_reader(f)
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
        msgs = [(ch.topic, m.log_time, json.loads(m.data)) for _, ch, m in reader.iter_messages()]
    assert json.loads(meta["hapticrig.header"]["json"])["law"]["K_N_per_m"] == 300.0
    assert len(msgs) == r.size and {t for t, _, _ in msgs} == {"/hapticrig/tick"}
    assert msgs[5][2]["x_hat_m"] == r["x_hat_m"][5]
    assert msgs[5][2]["measured_force_N"] is None  # the sim does not measure force (NaN)
    assert msgs[6][1] - msgs[5][1] == r["host_time_ns"][6] - r["host_time_ns"][5]


def test_kill_9_mid_run_leaves_a_readable_log_up_to_the_kill(tmp_path: Path) -> None:
    """A paced run killed with SIGKILL after ~1 s: the file opens, no record is
    corrupt, ticks are consecutive, and the last record is < 100 ms before the kill."""
    path = tmp_path / "killed.hrlog"
    cmd = [
        sys.executable,
        "-m",
        "hapticrig.cli",
        "run",
        "--device",
        "sim://phantom?x0=0.002",
        "--K",
        "300",
        "--B",
        "0.5",
        "--f0",
        "100",
        "--n",
        "2",
        "--duration",
        "30",
        "--clock",
        "host",  # paced in real time, so the kill lands mid-run
        "--log",
        str(path),
    ]
    proc = subprocess.Popen(cmd, env=_env(), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:
            if path.exists() and path.stat().st_size > 65536 + 96 * 200:
                break
            time.sleep(0.02)
        else:
            pytest.fail("the run did not start logging")
        time.sleep(1.0)
        kill_ns = time.monotonic_ns()  # CLOCK_MONOTONIC, as the log's time origin
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == -signal.SIGKILL
    log = load(path)
    assert log.summary is None  # no clean close
    assert log.corrupt.size == 0
    assert log.records.size > 1000
    origin = log.header["time_origin"]["monotonic_ns"]
    last_ns = origin + int(log.records["host_time_ns"][-1])
    assert 0 <= kill_ns - last_ns < 100_000_000, (kill_ns - last_ns) * 1e-6
    li = info(path)
    assert li.clean is False and li.dropped is None
    assert li.records + li.overruns == int(log.records["tick"][-1]) + 1
