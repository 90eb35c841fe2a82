"""Loop jitter and overruns with and without the live view (``hapticrig run --live``).

Runs ``hapticrig run`` on ``sim://phantom`` with the host clock at 1 kHz for
``--duration`` seconds (default 10), each tick logged, three ways:

1. without ``--live``;
2. with ``--live`` and a Foxglove WebSocket client subscribed to every channel
   (state at the default 200 Hz);
3. with ``--live --live-rate 0`` (every tick streamed) and the same client.

and prints, from each run's log: overruns (deadlines without a tick), the tick
lateness against its absolute deadline (``host_time - tick * T``: p50, p99, max)
and the period's standard deviation, plus the stream's sent / dropped counts and
the CPU time of its thread (the SDK's server threads not included).

    .venv/bin/python tests/bench/bench_live.py [--duration 10] [--rounds 1]
"""

from __future__ import annotations

import argparse
import asyncio
import json
import re
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

from hapticrig.logfile import load

ROOT = Path(__file__).resolve().parents[2]


async def _watch(url: str, counts: dict[str, int]) -> None:
    import websockets

    async with websockets.connect(url, subprotocols=["foxglove.sdk.v1"], max_size=None) as ws:
        sub = 0
        try:
            async for frame in ws:
                if isinstance(frame, str):
                    msg = json.loads(frame)
                    if msg.get("op") == "advertise":
                        subs = []
                        for ch in msg["channels"]:
                            sub += 1
                            subs.append({"id": sub, "channelId": ch["id"]})
                        await ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
                elif frame[0] == 1:
                    counts["messages"] += 1
        except websockets.ConnectionClosed:
            pass


def _client(url: str, counts: dict[str, int]) -> None:
    deadline = time.monotonic() + 10
    while True:
        try:
            asyncio.run(_watch(url, counts))
            return
        except OSError:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.05)


def run_once(duration_s: float, live: str | None, folder: Path) -> dict[str, float]:
    """One run; ``live`` is None, "200" or "0" (the --live-rate)."""
    log = folder / f"live-{live}.hrlog"
    argv = [sys.executable, "-m", "hapticrig.cli", "run", "--device", "sim://phantom?x0=0.002"]
    argv += ["--K", "300", "--B", "0.5", "--f0", "100", "--n", "2", "--clock", "host"]
    argv += ["--rate", "1000", "--duration", str(duration_s), "--log", str(log)]
    counts = {"messages": 0}
    client = None
    if live is not None:
        argv += ["--live", "--live-port", "0", "--live-rate", live, "--live-wait", "20"]
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert proc.stderr is not None
    tail = ""
    if live is not None:
        for line in proc.stderr:
            m = re.search(r"live view on (ws://\S+)", line)
            if m:
                client = threading.Thread(target=_client, args=(m.group(1), counts))
                client.start()
                break
    _, err = proc.communicate()
    tail = err
    if proc.returncode != 0:
        raise RuntimeError(f"run failed ({proc.returncode}): {err}")
    if client is not None:
        client.join(30)
    lf = load(log)
    r = lf.records
    period = 1e-3
    t = r["host_time_ns"].astype(np.int64) * 1e-9
    lateness = t - r["tick"].astype(np.float64) * period
    lateness -= lateness.min()
    m = re.search(r"live view: sent (\d+), dropped (\d+) \(stream thread CPU (\S+) s\)", tail)
    return {
        "overruns": float(lf.summary["overruns"]),
        "late_p50_us": float(np.percentile(lateness, 50) * 1e6),
        "late_p99_us": float(np.percentile(lateness, 99) * 1e6),
        "late_max_us": float(lateness.max() * 1e6),
        "period_std_us": float(np.diff(t).std() * 1e6),
        "sent": float(m.group(1)) if m else 0.0,
        "dropped": float(m.group(2)) if m else 0.0,
        "client_messages": float(counts["messages"]),
        "stream_cpu_s": float(m.group(3)) if m else 0.0,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=10.0, help="run length [s] (default 10)")
    ap.add_argument("--rounds", type=int, default=1, help="repetitions of the three runs")
    args = ap.parse_args()
    cases = [("no --live", None), ("--live (200 Hz)", "200"), ("--live-rate 0", "0")]
    print(
        f"host clock 1 kHz, sim://phantom, {args.duration:g} s per run; lateness = tick time "
        "minus its deadline (relative to the earliest)"
    )
    head = (
        f"{'case':<16} {'overruns':>8} {'late p50':>9} {'p99':>9} {'max':>10} "
        f"{'period sd':>10} {'sent':>7} {'dropped':>8} {'client':>7} {'stream CPU':>10}"
    )
    print(head)
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(args.rounds):
            for name, live in cases:
                s = run_once(args.duration, live, Path(tmp))
                print(
                    f"{name:<16} {s['overruns']:>8.0f} {s['late_p50_us']:>7.1f}us "
                    f"{s['late_p99_us']:>7.1f}us {s['late_max_us']:>8.1f}us "
                    f"{s['period_std_us']:>8.1f}us {s['sent']:>7.0f} {s['dropped']:>8.0f} "
                    f"{s['client_messages']:>7.0f} {s['stream_cpu_s']:>9.3f}s",
                    flush=True,
                )


if __name__ == "__main__":
    main()
