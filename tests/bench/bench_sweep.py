"""Benchmark: `hapticrig sweep` throughput on Dask, the scheduler's overhead per
chunk, and the extrapolated time of a 10^6-point sweep on 100 workers.

Run:  PYTHONPATH=python:BUILD/python python tests/bench/bench_sweep.py [--points 24]
      [--search paper|continuous] [--chunk 4]

Prints, on this machine:
  1. points per second of a sweep of distinct designs (no deduplication) on a local
     Dask cluster of 1 and of 2 worker processes (cluster started and warmed first,
     so the figure is the sweep's own), with the CPU time of one point;
  2. the scheduler's overhead per chunk, two ways: the round trip of an empty task
     through the same client.map / as_completed path (1 worker, 200 tasks), and the
     sweep's own (workers x wall - time inside the tasks) / chunks, which also counts
     the client's parquet writes and the idle tail;
  3. the chunk size that keeps that overhead under 5 % of the work;
  4. the extrapolated wall time of 10^6 points on 100 such workers;
  5. the searches the normalized groups save on the issue's example spec and on a
     [normalized] spec.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import tempfile
import time
from pathlib import Path

from distributed import Client, LocalCluster, as_completed

from hapticrig.sweep import group_points, parse_spec, run_sweep


def _noop(x: int) -> dict:
    return {"index": x}


def _spec(n_points: int, search: str, chunk: int):
    # distinct designs only: b varies, so no two points share a normalized design
    return parse_spec(
        {
            "device": {
                "m": 0.25,
                "b": {"start": 0.2, "stop": 2.0, "num": n_points},
                "c": 0.1,
                "delta": 5e-5,
                "T": 1e-3,
                "td": 3e-3,
            },
            "compute": {
                "regions": ["A1", "B1", "B2"],
                "search": search,
                "chunk_designs": chunk,
            },
        }
    )


def _cluster(n: int) -> tuple[LocalCluster, Client]:
    cluster = LocalCluster(
        n_workers=n,
        threads_per_worker=1,
        processes=True,
        dashboard_address=None,
        silence_logs=logging.WARNING,
    )
    client = Client(cluster)
    client.run(__import__, "hapticrig.sweep.execute")  # imports done before timing
    return cluster, client


def _roundtrip_s(client: Client, n: int = 200) -> float:
    t0 = time.perf_counter()
    futs = client.map(_noop, range(n), pure=False)
    for f in as_completed(futs):
        f.result()
    return (time.perf_counter() - t0) / n


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, default=24, help="design points (default 24)")
    ap.add_argument("--search", choices=("paper", "continuous"), default="paper")
    ap.add_argument("--chunk", type=int, default=4, help="designs per chunk (default 4)")
    args = ap.parse_args()
    spec = _spec(args.points, args.search, args.chunk)
    print(
        f"sweep of {spec.n_points} distinct designs, regions A1 B1 B2, orders 1-4, "
        f"search {args.search}, {args.chunk} designs per chunk"
    )
    rows = {}
    roundtrip = None
    for n in (1, 2):
        cluster, client = _cluster(n)
        try:
            if n == 1:
                roundtrip = _roundtrip_s(client)
            with tempfile.TemporaryDirectory() as tmp:
                s = run_sweep(spec, Path(tmp), scheduler=cluster.scheduler_address, progress=False)
                meta = json.loads((Path(tmp) / "sweep.json").read_text())
        finally:
            client.close()
            cluster.close()
        t = meta["timings"]
        wall = t["compute_wall_s"]
        busy = t["task_compute_sum_s"]
        rows[n] = {
            "points_per_s": s.n_points / wall,
            "cpu_point_s": t["task_cpu_sum_s"] / s.n_points,
            "wall_point_s": busy / s.n_points,
            "overhead_per_chunk_s": max(0.0, n * wall - busy) / s.chunks_run,
            "wall_s": wall,
            "chunks": s.chunks_run,
        }
    print(
        f"\n{'workers':>8}{'wall s':>9}{'points/s':>10}{'CPU s/point':>13}"
        f"{'in-task s/point':>17}{'overhead/chunk s':>18}"
    )
    for n, r in rows.items():
        print(
            f"{n:>8}{r['wall_s']:>9.2f}{r['points_per_s']:>10.2f}{r['cpu_point_s']:>13.3f}"
            f"{r['wall_point_s']:>17.3f}{r['overhead_per_chunk_s']:>18.4f}"
        )
    print(
        "(in-task s/point above CPU s/point is time the worker waited for a core; "
        "overhead/chunk = (workers x wall - in-task time) / chunks: scheduling, the "
        "client's parquet writes and idle tail)"
    )
    speedup = rows[2]["points_per_s"] / rows[1]["points_per_s"]
    print(f"speed-up 1 -> 2 workers: {speedup:.2f}x (the machine's 2 cores are shared)")
    t_point = rows[1]["cpu_point_s"]
    print(
        f"\nscheduler round trip of an empty task (1 worker, 200 tasks): {1e3 * roundtrip:.2f} ms"
    )
    ovh = max(roundtrip, rows[1]["overhead_per_chunk_s"])
    need = math.ceil(ovh / (0.05 * t_point))
    print(
        f"overhead per chunk (1 worker) {1e3 * ovh:.1f} ms vs {1e3 * t_point:.0f} ms CPU "
        "per point: "
        f"{need} point(s) per chunk keep it under 5 % "
        f"(at {args.chunk}: {100 * ovh / (args.chunk * t_point):.1f} %)"
    )
    N, W = 1_000_000, 100
    chunk = max(need, 64)
    n_tasks = math.ceil(N / chunk)
    compute = N * t_point / W
    overhead = n_tasks * ovh / W
    sched_serial = n_tasks * roundtrip  # upper bound: the scheduler handles tasks one at a time
    total = max(compute + overhead, sched_serial)
    print(
        f"\n10^6 points on {W} workers like these, {chunk} designs per chunk ({n_tasks} tasks): "
        f"{compute:.0f} s compute + {overhead:.0f} s overhead = {total / 3600:.2f} h "
        f"(scheduler serial bound {sched_serial:.0f} s); without deduplication"
    )
    # deduplication on the issue's example
    issue = parse_spec(
        {
            "device": {
                "m": 0.25,
                "b": [0.2, 0.5, 1.0],
                "c": 0.1,
                "delta": {"start": 1e-6, "stop": 1e-4, "num": 20, "log": True},
                "T": [1e-3, 5e-4, 2.5e-4],
                "td": [0.0, 1e-3, 3e-3],
            }
        }
    )
    print("\nsearches the normalized groups save:")
    for ranges in ("physical", "scaled"):
        sp = issue._replace(compute=issue.compute._replace(ranges=ranges))
        d = int(group_points(sp.points(), sp.compute).max()) + 1
        print(
            f"  issue example, ranges = {ranges:8s}: {sp.n_points} points, {d} searches "
            f"({100 * (1 - d / sp.n_points):.1f} % saved)"
        )
    norm = parse_spec(
        {
            "device": {"m": [0.1, 0.25, 0.5], "T": [1e-3, 5e-4, 2.5e-4], "delta": [2.5e-5, 5e-5]},
            "normalized": {
                "bT_m": {"start": 2e-4, "stop": 4e-3, "num": 10, "log": True},
                "td_T": [0.0, 1.0, 3.0],
                "cT2_mdelta": {"start": 1e-3, "stop": 3e-2, "num": 10, "log": True},
            },
        }
    )
    d = int(group_points(norm.points(), norm.compute).max()) + 1
    print(
        f"  [normalized] 10 bT/m x 3 td/T x 10 friction over 3 m x 3 T x 2 delta: "
        f"{norm.n_points} points, {d} searches ({100 * (1 - d / norm.n_points):.1f} % saved)"
    )


if __name__ == "__main__":
    main()
