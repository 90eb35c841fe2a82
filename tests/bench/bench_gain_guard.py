"""Cost of the loop's gains-envelope guard (GainGuard) per tick.

Prints the tick compute time (read -> law -> safety -> write, the loop's own
statistics, p50/p99/p99.9 [us]) and the wall time of a lockstep run of
100,000 ticks on the simulated example device, for: no envelope; the
envelope with no gain change (one branch per tick); and a ramp that
changes K on every tick, each change checked against the envelope and
applied through SetGains.

Run:  PYTHONPATH=python:build/NAME/python python tests/bench/bench_gain_guard.py [--repeats N]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import hapticrig as hr
from hapticrig.loop import LoopOptions, run_law

ENVELOPE = Path(__file__).resolve().parents[1] / "fuzz/envelope/corpus/example-gains.json"


def _law(period_s: float) -> hr.ControlLaw:
    return hr.SpringDamperLaw(K=80.0, B=1.0, f0=75.0, n=1, k=0, T=period_s)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3, help="runs per case (best kept)")
    args = parser.parse_args()
    ramp = [{"t_s": 0.0, "K_N_per_m": 110.0, "ramp_s": 99.0}]  # inside: every change applied
    cases = [
        ("no envelope", {}),
        ("envelope, no change", {"gains": str(ENVELOPE)}),
        ("envelope, a checked change every tick", {"gains": str(ENVELOPE), "gain_schedule": ramp}),
    ]
    print(f"{'case':40s} {'p50 us':>8s} {'p99 us':>8s} {'p99.9 us':>9s} {'wall s':>8s} changes")
    for label, kw in cases:
        best = None
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            run = run_law(
                "sim://example?x0=0.002",
                _law,
                LoopOptions(duration_s=100.0, **kw),
                keep_records=False,
            )
            wall = time.perf_counter() - t0
            if best is None or wall < best[0]:
                best = (wall, run.summary)
        assert best is not None
        wall, s = best
        c = s.statistics["compute"]
        print(
            f"{label:40s} {c['p50_us']:8.3f} {c['p99_us']:8.3f} {c['p999_us']:9.3f} "
            f"{wall:8.3f} {s.gain_changes_applied}"
        )


if __name__ == "__main__":
    main()
