"""Soak benchmark: the real-time loop at 1 kHz (host clock) on the simulated Phantom for
10 minutes (``--duration-s``), logging every tick, printing over time:

* the process's resident memory (VmRSS from /proc/self/status) [MiB];
* the log records on disk so far and, from the tick indices in them, the overruns
  (deadlines without a tick: gaps in the tick index) and late ticks per interval;

and at the end the loop summary, the log writer counters and the verdicts the issue
asks for: no memory growth (RSS at the end minus RSS after the first interval) and no
lost log records (records in the file == ticks run, ring drops == disk losses == 0).

Run as a benchmark, not in CI::

    PYTHONPATH=python:build/NAME/python python tests/bench/bench_soak.py            # 10 min
    PYTHONPATH=python:build/NAME/python python tests/bench/bench_soak.py --duration-s 60
"""

from __future__ import annotations

import argparse
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

from hapticrig.control import SpringDamperLaw
from hapticrig.logfile import load, read_header, record_dtype
from hapticrig.loop import LoopOptions, run_law

FLAG_LATE = 1 << 6


def rss_mib() -> float:
    """Resident set size of this process [MiB]."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    raise RuntimeError("no VmRSS in /proc/self/status")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration-s", type=float, default=600.0, help="soak length [s]")
    ap.add_argument("--interval-s", type=float, default=30.0, help="print period [s]")
    ap.add_argument("--rate-hz", type=float, default=1000.0)
    ap.add_argument("--device", default="sim://phantom?x0=0.002")
    args = ap.parse_args()

    with tempfile.TemporaryDirectory() as tmp:
        log_path = Path(tmp) / "soak.hrlog"
        result: dict[str, object] = {}

        def run() -> None:
            opts = LoopOptions(rate_hz=args.rate_hz, duration_s=args.duration_s, clock="host")
            result["r"] = run_law(
                args.device,
                lambda T: SpringDamperLaw(K=200.0, B=0.5, f0=100.0, n=1, T=T),
                opts,
                log_path=log_path,
                keep_records=False,
            )

        rss0 = rss_mib()
        worker = threading.Thread(target=run)
        t0 = time.monotonic()
        worker.start()
        while not log_path.exists() and worker.is_alive():
            time.sleep(0.05)
        header = read_header(log_path)
        header_bytes, dt = header["header_bytes"], record_dtype(header)
        print(f"soak: {args.duration_s:.0f} s at {args.rate_hz:.0f} Hz on {args.device}")
        print(f"{'t [s]':>7} {'RSS [MiB]':>10} {'records':>9} {'overruns':>9} {'late':>6}")
        seen, last_tick, rss_first = 0, -1, None
        while worker.is_alive():
            worker.join(timeout=args.interval_s)
            n = (log_path.stat().st_size - header_bytes) // dt.itemsize
            offset = header_bytes + seen * dt.itemsize  # only the records new since last time
            recs = np.fromfile(log_path, dtype=dt, count=n - seen, offset=offset)
            new_ticks = recs["tick"].astype(np.int64)
            prev = np.concatenate(([last_tick], new_ticks[:-1]))
            overruns = int(np.sum(new_ticks - prev - 1))
            late = int(np.count_nonzero(recs["flags"] & FLAG_LATE))
            if n > seen:
                last_tick = int(new_ticks[-1])
            seen = n
            rss = rss_mib()
            if rss_first is None:
                rss_first = rss
            print(f"{time.monotonic() - t0:7.1f} {rss:10.2f} {n:9d} {overruns:9d} {late:6d}")
        rss_end = rss_mib()  # before the log is loaded into this process below
        r = result["r"]
        log = load(log_path)
        summary = r.summary.to_dict()  # type: ignore[attr-defined]
        writer = (log.summary or {}).get("writer", {})
        print(r.summary.report())  # type: ignore[attr-defined]
        print(f"log: {len(log.records)} records, {len(log.corrupt)} corrupt; writer {writer}")
        growth = rss_end - (rss_first if rss_first is not None else rss0)
        lost = summary["ticks"] - len(log.records)
        print(
            f"verdict: RSS growth after the first interval {growth:+.2f} MiB; "
            f"log records lost {lost} (ring dropped {summary['log_ring_dropped']}); "
            f"overruns {summary['overruns']} of {summary['deadlines_planned']} deadlines "
            f"({100.0 * summary['overruns'] / max(summary['deadlines_planned'], 1):.3f} %)"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
