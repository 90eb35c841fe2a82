"""The live view: a Foxglove WebSocket client watching ``hapticrig run --live`` on sim://.

The client speaks the Foxglove WebSocket protocol (``websockets`` from PyPI): it reads
the server's ``advertise`` messages, subscribes to every channel as it appears, and
decodes the binary ``messageData`` frames (opcode 1, subscription id u32, log time
u64, payload). The values it receives must equal the log file's for the same ticks.
"""

from __future__ import annotations

import asyncio
import json
import math
import os
import re
import struct
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

websockets = pytest.importorskip("websockets")
pytest.importorskip("foxglove")

import hapticrig as hr  # noqa: E402
from hapticrig.live import (  # noqa: E402
    EVENTS_TOPIC,
    GAINS_TOPIC,
    STATS_TOPIC,
    TICK_TOPIC,
    LiveOptions,
    LiveStream,
    LiveViewError,
)
from hapticrig.logfile import load  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]


async def _watch(url: str, timeout_s: float) -> dict[str, list[tuple[int, dict]]]:
    """Subscribe to every advertised channel; collect (log time, message) per topic."""
    received: dict[str, list[tuple[int, dict]]] = {}
    topics: dict[int, str] = {}
    next_sub = 1
    async with websockets.connect(
        url, subprotocols=["foxglove.sdk.v1", "foxglove.websocket.v1"], max_size=None
    ) as ws:
        try:
            async with asyncio.timeout(timeout_s):
                async for frame in ws:
                    if isinstance(frame, str):
                        msg = json.loads(frame)
                        if msg.get("op") == "advertise":
                            subs = []
                            for ch in msg["channels"]:
                                topics[next_sub] = ch["topic"]
                                subs.append({"id": next_sub, "channelId": ch["id"]})
                                next_sub += 1
                            await ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
                        continue
                    if frame[0] != 1:  # only messageData
                        continue
                    sub, log_time = struct.unpack_from("<IQ", frame, 1)
                    payload = json.loads(frame[13:])
                    received.setdefault(topics[sub], []).append((log_time, payload))
        except websockets.ConnectionClosed:
            pass
    return received


def _connect_and_watch(url: str, timeout_s: float) -> dict[str, list[tuple[int, dict]]]:
    deadline = time.monotonic() + 10
    while True:
        try:
            return asyncio.run(_watch(url, timeout_s))
        except OSError:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.05)


def _start(argv: list[str]) -> tuple[subprocess.Popen, str]:
    env = dict(os.environ)
    proc = subprocess.Popen(
        [sys.executable, "-m", "hapticrig.cli", *argv],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
        cwd=ROOT,
    )
    assert proc.stderr is not None
    for line in proc.stderr:
        m = re.search(r"live view on (ws://\S+)", line)
        if m:
            return proc, m.group(1)
    proc.wait()
    raise AssertionError(f"no live view line; exit {proc.returncode}")


def _run_sim(
    uri: str,
    K: float,
    B: float,
    f0: float,
    n: int,
    *,
    duration_s: float,
    log: Path,
    max_force_N: float = 0.0,
) -> None:
    """The spring-damper on the simulated device's loop (lockstep), logged at ``log``."""
    opts = hr.LoopOptions(duration_s=duration_s)
    opts.safety.max_force_N = max_force_N
    law = lambda period_s: hr.SpringDamperLaw(K=K, B=B, f0=f0, n=n, k=0, T=period_s)  # noqa: E731
    hr.run_law(uri, law, opts, log_path=log, keep_records=False)


def test_live_run_streams_the_logged_ticks_stats_gains_and_end(tmp_path) -> None:
    """A host-clock 1 kHz sim:// run at --live-rate 100: the client gets every 10th tick
    with every field equal to the log's record of that tick, stamped with the run's
    UTC start + host time; 1 Hz loop statistics; the gains; the run's end as an event."""
    log = tmp_path / "run.hrlog"
    proc, url = _start(
        [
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
            "1.5",
            "--clock",
            "host",
            "--log",
            str(log),
            "--live",
            "--live-port",
            "0",
            "--live-rate",
            "100",
            "--live-wait",
            "20",
        ]
    )
    got = _connect_and_watch(url, timeout_s=60)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 0, err

    lf = load(log)
    records = lf.records
    by_tick = {int(t): i for i, t in enumerate(records["tick"])}
    origin = int(lf.header["time_origin"]["unix_ns"])
    ticks = got.get(TICK_TOPIC, [])
    # every 10th tick was sent or, if the stream fell behind (it runs at the lowest
    # priority), counted as dropped; the client got what was sent
    sent, dropped = map(int, re.search(r"live view: sent (\d+), dropped (\d+)", err).groups())
    assert sent + dropped == np.count_nonzero(records["tick"] % 10 == 0)
    assert len(ticks) == sent >= 10, {k: len(v) for k, v in got.items()}
    for log_time, msg in ticks:
        assert msg["tick"] % 10 == 0
        r = records[by_tick[msg["tick"]]]
        for name in records.dtype.names:
            v = r[name].item()
            if isinstance(v, float) and math.isnan(v):
                assert msg[name] is None, name
            else:
                assert msg[name] == v, (name, msg["tick"])
        assert msg["t_s"] == r["host_time_ns"] * 1e-9
        assert log_time == origin + int(r["host_time_ns"])
        flags = lf.header["flags"]
        assert msg["flag"] == {k: bool(int(r["flags"]) & b) for k, b in flags.items()}
    # the position moves (the spring pulls x0 = 2 mm back): a real run, not a constant
    assert len({m["x_hat_m"] for _, m in ticks}) > 5

    stats = [m for _, m in got.get(STATS_TOPIC, [])]
    assert stats and stats[-1]["records"] == records.size
    assert stats[-1]["overruns"] == lf.summary["overruns"]
    # the windows partition the records; a paced loop never ticks faster than its period
    assert sum(s["records_in_window"] for s in stats) == records.size
    done = [s for s in stats if s["period_mean_s"] is not None]
    assert done and all(s["period_mean_s"] > 0.95e-3 for s in done)
    gains = [m for _, m in got.get(GAINS_TOPIC, [])]
    assert gains and gains[-1]["K_N_per_m"] == 300 and gains[-1]["n"] == 2
    events = [m["message"] for _, m in got.get(EVENTS_TOPIC, [])]
    assert any(e.startswith("log run.hrlog: K = 300 N/m") for e in events), events
    assert any("run ended (run.hrlog): completed" in e for e in events), events


def test_live_publishes_a_refused_run_as_an_error_event(tmp_path) -> None:
    """Gains refused by the envelope: exit 2, and the client sees why as a level-4 log."""
    from hapticrig.analysis import uncoupled_k_max
    from hapticrig.envelope import build_envelope, save_envelope
    from hapticrig.experiments.trials import device_model

    device = "sim://phantom?td=0.005"
    gains = tmp_path / "gains.json"
    env = build_envelope(
        device_model(device), [(2, (50.0, 200.0), (0.0, 1.0))], k_max=uncoupled_k_max, grid=2
    )
    save_envelope(env, gains)
    proc, url = _start(
        [
            "run",
            "--device",
            device,
            "--K",
            "100000",
            "--B",
            "0.5",
            "--f0",
            "100",
            "--n",
            "2",
            "--duration",
            "1",
            "--gains",
            str(gains),
            "--live",
            "--live-port",
            "0",
            "--live-wait",
            "20",
        ]
    )
    got = _connect_and_watch(url, timeout_s=60)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 2
    errors = [m for _, m in got.get(EVENTS_TOPIC, []) if m["level"] == 4]
    assert any(
        "run refused or failed: gains refused by" in m["message"]
        and "K = 100000 N/m exceeds the envelope's limit" in m["message"]
        for m in errors
    ), errors


def test_a_stream_behind_the_loop_drops_the_oldest_samples_and_counts_them(tmp_path) -> None:
    """A 2 s lockstep run streamed every tick with room for 10 messages per read: the
    stream sends the newest 10 and counts the other 1990 dropped (none lost uncounted)."""
    log = tmp_path / "lockstep.hrlog"
    _run_sim("sim://phantom?x0=0.002", 300.0, 0.5, 100.0, 2, duration_s=2.0, log=log)
    n = load(log).records.size
    stream = LiveStream(log, LiveOptions(port=0, rate_hz=0, max_lag_s=0.01))
    stream.start()
    stream.close(linger_s=0)
    assert stream.sent == 10
    assert stream.sent + stream.dropped == n == 2000
    assert stream.corrupt == 0


def test_a_directory_of_trial_logs_is_streamed_log_by_log_with_flag_events(tmp_path) -> None:
    """Two lockstep trials in a directory (as identify and validate write them): each
    log is announced, its records streamed, its end reported; a force clipped at
    0.1 N from the first tick (K x0 = 0.6 N) raises one 'saturated' event at tick 0."""
    for name, max_force in (("trial-1.hrlog", 0.0), ("trial-2.hrlog", 0.1)):
        _run_sim(
            "sim://phantom?x0=0.002", 300.0, 0.5, 100.0, 2, duration_s=0.2,
            log=tmp_path / name, max_force_N=max_force,
        )  # fmt: skip
        time.sleep(0.01)  # distinct modification times: the order they were written
    stream = LiveStream(tmp_path, LiveOptions(port=0, rate_hz=0, max_lag_s=10))
    result: dict = {}
    client = threading.Thread(
        target=lambda: result.update(_connect_and_watch(f"ws://127.0.0.1:{stream.port}", 30))
    )
    client.start()
    assert stream.wait_for_subscriber(10)
    stream.start()
    stream.close()
    client.join(30)
    events = [m["message"] for _, m in result.get(EVENTS_TOPIC, [])]
    started = [e.split(":")[0] for e in events if e.startswith("log ")]
    assert started == ["log trial-1.hrlog", "log trial-2.hrlog"], events
    ended = [e for e in events if e.startswith("run ended")]
    assert len(ended) == 2 and all("completed" in e for e in ended), events
    saturated = [e for e in events if e.startswith("saturated")]
    assert len(saturated) == 1 and re.fullmatch(r"saturated at t = \S+ s, tick 0", saturated[0])
    assert stream.sent + stream.dropped == 400 and stream.dropped == 0


def test_live_options_name_the_bad_value() -> None:
    with pytest.raises(ValueError, match=r"--live-rate must be a rate >= 0 Hz .* got -1"):
        LiveOptions(rate_hz=-1)
    with pytest.raises(ValueError, match="--live-port must be 0..65535, got 70000"):
        LiveOptions(port=70000)
    with pytest.raises(ValueError, match=r"--live-wait must be >= 0 s, got nan"):
        LiveOptions(wait_s=float("nan"))


def test_a_taken_port_is_refused_with_the_fix(tmp_path) -> None:
    first = LiveStream(tmp_path / "a.hrlog", LiveOptions(port=0))
    try:
        with pytest.raises(LiveViewError, match=r"pass another --live-port \(0 picks a free one\)"):
            LiveStream(tmp_path / "b.hrlog", LiveOptions(port=first.port))
    finally:
        first.close(linger_s=0)


def test_shipped_layout_plots_channels_the_live_view_serves(tmp_path) -> None:
    """Every panel of rig/foxglove/hapticrig-live.json is placed in the layout and reads a
    topic and field the live view publishes (record fields from a real log's header)."""
    layout = json.loads((ROOT / "rig/foxglove/hapticrig-live.json").read_text())
    log = tmp_path / "l.hrlog"
    _run_sim("sim://phantom", 100.0, 0.0, 100.0, 1, duration_s=0.01, log=log)
    header = load(log).header
    fields = {
        TICK_TOPIC: {f["name"] for f in header["fields"]}
        | {"t_s"}
        | {f"flag.{k}" for k in header["flags"]},
        STATS_TOPIC: {
            "period_mean_s",
            "period_jitter_s",
            "period_max_s",
            "overruns",
            "overruns_in_window",
            "stream_dropped",
            "compute_mean_s",
            "compute_max_s",
            "stream_lag_s",
        },  # fmt: skip
        GAINS_TOPIC: {"K_N_per_m", "envelope_limit_K_N_per_m"},
    }

    def leaves(node):
        if isinstance(node, str):
            yield node
        else:
            yield from leaves(node["first"])
            yield from leaves(node["second"])

    placed = set(leaves(layout["layout"]))
    assert placed == set(layout["configById"])
    topics_used = set()
    for panel, cfg in layout["configById"].items():
        for p in cfg.get("paths", []):
            topic, _, field = p["value"].partition(".")
            assert field in fields[topic], (panel, p["value"])
            topics_used.add(topic)
        for key in ("topicPath", "topicToRender"):
            if key in cfg:
                topics_used.add(cfg[key])
    assert topics_used == {TICK_TOPIC, STATS_TOPIC, GAINS_TOPIC, EVENTS_TOPIC}
