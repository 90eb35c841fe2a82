"""Benchmark: the Table I search (stiffest K per region) against the way a user
would do it today with python-control, and the speed/accuracy trade of the
search's tolerances.

Run:  PYTHONPATH=python:BUILD/python python tests/bench/bench_limits.py [--quick]
          [--before TREE/python]

Prints, in one run on the same machine:
  0. before/after: the paper-grid search, the global continuous search and the
     array classifier of this tree against an older tree's Python code (--before
     OLD/python, e.g. a detached worktree ``git worktree add --detach ../old REV``;
     its _core is the installed one), run in a subprocess on the same inputs
     (skipped without --before);
  1. hapticrig.analysis.stiffest on the paper grid (CPU and wall time, result);
  2. the same grid with python-control: for each node L(z) with K = 1 is built as a
     transfer function and control.margin gives the stiffness limit (GM); the
     quantization limits are the same closed forms;
  3. python-control pole checks on a K grid of 1 N/m (stop at the first unstable K)
     on a few nodes, extrapolated to the whole grid;
  4. errors of K_max against a tight-tolerance reference for several settings of
     the tolerances, with their times: the grid search, and the global certified
     continuous search (rel. tolerance vs time, the gap it proved);
  5. the classifier: configurations per second of the vectorized batch, of the
     per-configuration path, and of python-control (closed-loop poles of each
     configuration, the stability part alone), on the same random set.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import time
import warnings

import numpy as np

import hapticrig as hr
from hapticrig.analysis import (
    PAPER_GRID,
    SearchOptions,
    StabilityTolerances,
    classify,
    malicious_k_max,
    quantization_passive_k_max,
    spring_damper_q,
    stiffest,
    uncoupled_k_max,
    zoh_plant,
)


def timed(fn, *a, **kw):
    w0, c0 = time.perf_counter(), time.process_time()
    out = fn(*a, **kw)
    return out, time.process_time() - c0, time.perf_counter() - w0


def loop_tf(control, model, B, f0, n):
    """L(z) of Eq. (22) with K = 1 as a python-control transfer function."""
    T, k = model.T, model.delay_samples()
    g = zoh_plant(model.m, model.b, T)
    qb = spring_damper_q(0.0, B, f0, n, k, T)
    P = np.polynomial.polynomial
    num = P.polymul(g.num, np.concatenate([np.zeros(k), qb.den]))
    den = P.polyadd(P.polymul(g.den, qb.den), P.polymul(g.num, qb.num))
    size = max(num.size, den.size)
    return control.tf(np.pad(num, (0, size - num.size)), np.pad(den, (0, size - den.size)), T)


def control_margin_search(control, model, orders):
    best = {"B1": (0.0,), "B2": (0.0,)}
    for n in orders:
        for B in PAPER_GRID.B:
            for f0 in PAPER_GRID.f0:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    gm = control.margin(loop_tf(control, model, B, f0, n))[0]
                ks = gm if np.isfinite(gm) else 0.0
                for name, kq in (
                    ("B1", quantization_passive_k_max(model, B, f0, n)),
                    ("B2", malicious_k_max(model, B, f0, n, "table1")),
                ):
                    v = min(ks, kq)
                    if v > best[name][0]:
                        best[name] = (v, B, 2 * math.pi * f0, n)
    return best


def control_pole_grid(control, model, nodes, dK=1.0, K_top=4000.0):
    out = []
    for B, f0, n in nodes:
        L = loop_tf(control, model, B, f0, n)
        K = dK
        last = 0.0
        while K <= K_top:
            cl = control.feedback(K * L, 1)
            if np.max(np.abs(control.poles(cl))) >= 1.0:
                break
            last = K
            K += dK
        out.append(last)
    return out


_SIDE_BY_SIDE = r"""
import json, sys, time
import numpy as np
import hapticrig as hr
from hapticrig.analysis import classify, stiffest

model = hr.load_model("example")
out = {"tree": hr.__path__[0]}
stiffest(model, grid="paper")
best = None
for _ in range(10):
    c0, w0 = time.process_time(), time.perf_counter()
    r = stiffest(model, grid="paper")
    t = (time.process_time() - c0, time.perf_counter() - w0)
    best = t if best is None or t[0] < best[0] else best
out["grid"] = best
out["grid_K"] = {k: v.K_max for k, v in r.regions.items()}
c0, w0 = time.process_time(), time.perf_counter()
r = stiffest(model, regions=("A1", "B1", "B2"))
out["continuous"] = (time.process_time() - c0, time.perf_counter() - w0)
out["continuous_K"] = {k: v.K_max for k, v in r.regions.items()}
out["continuous_gap"] = {k: getattr(v, "certified_gap", float("nan")) for k, v in r.regions.items()}
rng = np.random.default_rng(16)
M = int(sys.argv[1])
n = rng.integers(1, 5, M)
K, B, f0 = rng.uniform(1, 3000, M), rng.uniform(0, 20, M), rng.uniform(5, 500, M)
try:
    classify(model, K[:100], B[:100], f0[:100], n[:100])
    rows, how = M, "arrays"
except (TypeError, ValueError):
    # a tree without the array classifier: its per-configuration loop on a subset
    rows, how = min(M, 2000), "per-configuration loop"
c0, w0 = time.process_time(), time.perf_counter()
if how == "arrays":
    classify(model, K, B, f0, n)
else:
    for i in range(rows):
        classify(model, float(K[i]), float(B[i]), float(f0[i]), int(n[i]))
out["classify"] = (rows, time.process_time() - c0, time.perf_counter() - w0, how)
print("JSON" + json.dumps(out))
"""


def side_by_side(before: str | None, M: int) -> None:
    """Section 0: the same script on the older tree (subprocess) and on this one."""
    runs = {}
    trees = [("after", os.environ.get("PYTHONPATH", ""))]
    if before:
        if os.path.isdir(before):
            trees.insert(0, ("before", before))
        else:
            print(f"   (no older tree at {before}: the before column is skipped)")
    for label, path in trees:
        env = dict(os.environ, PYTHONPATH=path)
        proc = subprocess.run(
            [sys.executable, "-c", _SIDE_BY_SIDE, str(M)],
            env=env,
            capture_output=True,
            text=True,
            check=False,
        )
        line = next((x for x in proc.stdout.splitlines() if x.startswith("JSON")), None)
        if line is None:
            print(f"   {label}: failed\n{proc.stderr[-2000:]}")
            continue
        runs[label] = json.loads(line[4:])
    for label, r in runs.items():
        g, c, (m, cc, cw, how) = r["grid"], r["continuous"], r["classify"]
        gaps = ", ".join(f"{k} {v:.1e}" for k, v in r["continuous_gap"].items() if v is not None)
        print(f"   {label} ({r['tree']}):")
        print(f"     grid paper, 3 regions: {g[0]:.3f} s CPU {g[1]:.3f} s wall (best of 10)")
        print(f"     continuous global A1, B1, B2: {c[0]:.2f} s CPU {c[1]:.2f} s wall; gaps {gaps}")
        ks = ", ".join(f"{k} {v:.2f}" for k, v in r["continuous_K"].items())
        print(f"       K_max {ks}")
        print(
            f"     classify ({how}): {m} in {cw:.2f} s wall = {m / cw:,.0f}/s ({m / cc:,.0f}/s CPU)"
        )
    if len(runs) == 2:
        b, a = runs["before"], runs["after"]
        same = all(abs(a["grid_K"][k] / b["grid_K"][k] - 1) < 1e-9 for k in a["grid_K"])
        rate = {x: r["classify"][0] / r["classify"][1] for x, r in runs.items()}
        wrate = {x: r["classify"][0] / r["classify"][2] for x, r in runs.items()}
        print(
            f"   after/before speed-up, CPU (wall): grid {b['grid'][0] / a['grid'][0]:.1f}x "
            f"({b['grid'][1] / a['grid'][1]:.1f}x; same grid K_max: {same}), continuous "
            f"{b['continuous'][0] / a['continuous'][0]:.1f}x "
            f"({b['continuous'][1] / a['continuous'][1]:.1f}x), classify per configuration "
            f"{rate['after'] / rate['before']:.1f}x ({wrate['after'] / wrate['before']:.1f}x)"
        )


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--quick", action="store_true", help="fewer python-control nodes")
    ap.add_argument(
        "--before",
        default="",
        help="python/ directory of an older tree to compare against (default: skip)",
    )
    args = ap.parse_args()
    import control

    model = hr.load_model("example")
    print(f"device: {model}")
    print("\n0. before/after, same machine, same run")
    side_by_side(args.before or None, 20000 if args.quick else 100000)
    print("\n1. hapticrig stiffest, paper grid (B = linspace(0,20,20), f0 = 10..500 Hz, n = 1..4)")
    stiffest(model, grid="paper")  # warm caches and imports
    res, cpu, wall = timed(stiffest, model, grid="paper")
    for name, r in res.regions.items():
        w0 = "-" if r.w0 is None else f"{r.w0:.1f}"
        print(
            f"   {name}: K_max = {r.K_max:9.3f} N/m  B = {r.B:6.3f}  w0 = {w0:>6}  "
            f"n = {r.n}  ({r.binding})"
        )
    print(f"   time: {cpu:.3f} s CPU, {wall:.3f} s wall")
    ours_cpu = cpu

    orders = (3, 4) if args.quick else (1, 2, 3, 4)
    nodes_frac = len(orders) / 4
    print(f"\n2. python-control: control.margin of L(z) at every node (orders {orders})")
    best, cpu, wall = timed(control_margin_search, control, model, orders)
    for name, v in best.items():
        print(f"   {name}: K_max = {v[0]:9.3f} N/m  B = {v[1]:6.3f}  w0 = {v[2]:6.1f}  n = {v[3]}")
        err = abs(v[0] / res.regions[name].K_max - 1)
        print(f"        relative difference to hapticrig: {err:.2e}")
    full = cpu / nodes_frac
    print(
        f"   time: {cpu:.3f} s CPU ({full:.2f} s for all four orders); "
        f"hapticrig is {full / ours_cpu:.0f}x faster"
    )

    nodes = (
        [(B, 80.0, 4) for B in PAPER_GRID.B[[13, 14]]]
        if args.quick
        else [(B, 80.0, 4) for B in PAPER_GRID.B[[5, 10, 13, 14, 15]]]
    )
    print(f"\n3. python-control pole checks on a 1 N/m K grid, {len(nodes)} nodes")
    ks, cpu, wall = timed(control_pole_grid, control, model, nodes)
    for (B, f0, n), kk in zip(nodes, ks, strict=True):
        exact = uncoupled_k_max(model, B, f0, n)
        print(f"   B = {B:6.3f} f0 = {f0} n = {n}: grid K_max = {kk:7.1f}  exact = {exact:9.3f}")
    per_node = cpu / len(nodes)
    print(
        f"   time: {cpu:.2f} s CPU = {per_node:.2f} s/node -> {per_node * 4000:.0f} s for the "
        f"4000-node grid (extrapolated); hapticrig is {per_node * 4000 / ours_cpu:.0f}x faster"
    )

    print("\n4. speed/accuracy of the tolerances (error of K_max vs a tight reference)")
    tight = SearchOptions(
        B_xatol=1e-6,
        f0_xatol=1e-5,
        n_theta=16384,
        search_n_theta=4096,
        stability=StabilityTolerances(real_root_rel=1e-6, polish_steps=6, verify_rel=1e-7),
        refine_within=0.05,
    )
    print("   grid search (exact per node): passivity frequency grid and polishing")
    ref_grid, cpu, _ = timed(stiffest, model, grid="paper", options=tight)
    print(f"     reference n_theta=16384, polish 6: {cpu:.3f} s CPU")
    for n_theta, polish in ((64, 0), (256, 0), (2048, 3)):
        opts = SearchOptions(
            n_theta=n_theta,
            search_n_theta=min(n_theta, 512),
            stability=StabilityTolerances(polish_steps=polish),
        )
        r, cpu, _ = timed(stiffest, model, grid="paper", options=opts)
        errs = ", ".join(
            f"{k} {abs(r.regions[k].K_max / ref_grid.regions[k].K_max - 1):.1e}" for k in r.regions
        )
        print(f"     n_theta={n_theta:5d} polish={polish}: {cpu:.3f} s CPU; rel. error {errs}")
    print(
        "   global certified continuous search (B 0-20 Ns/m, f0 1 Hz-Nyquist, n 1-4), A1, B1, B2:"
    )
    regions = ("A1", "B1", "B2")
    settings = (
        ((3e-2, 400), (1e-2, 1500)) if args.quick else ((3e-2, 400), (1e-2, 1500), (3e-3, 6000))
    )
    runs = []
    for rel, cap in settings:
        opts = SearchOptions(certify_rel=rel, certify_max_boxes=cap)
        r, cpu, wall = timed(stiffest, model, regions=regions, options=opts)
        runs.append((rel, cap, r, cpu, wall))
    ref = {k: max(run[2].regions[k].K_max for run in runs) for k in regions}
    for rel, cap, r, cpu, wall in runs:
        cells = ", ".join(
            f"{k} {r.regions[k].K_max:.2f} (err {abs(r.regions[k].K_max / ref[k] - 1):.1e}, "
            f"gap {r.regions[k].certified_gap:.1e})"
            for k in regions
        )
        print(f"     rel_tol={rel:g} max_boxes={cap}: {cpu:.2f} s CPU {wall:.2f} s wall; {cells}")
    print("     (err: against the best of these runs; gap: proven relative upper bound)")

    print("\n5. classifier throughput, random configurations of the example device")
    rng = np.random.default_rng(16)
    M = 20000 if args.quick else 100000
    n = rng.integers(0, 5, M)
    K = rng.uniform(1, 3000, M)
    B = rng.uniform(0, 20, M)
    f0 = np.where(n > 0, rng.uniform(5, 500, M), np.nan)
    classify(model, K[:100], B[:100], f0[:100], n[:100])
    _, cpu, wall = timed(classify, model, K, B, f0, n)
    print(f"   vectorized batch: {M} configurations in {wall:.2f} s wall = {M / wall:,.0f}/s")
    m1 = 200
    _, cpu1, wall1 = timed(
        lambda: [
            classify(model, K[i], B[i], None if n[i] == 0 else f0[i], int(n[i])) for i in range(m1)
        ]
    )
    print(f"   per-configuration path: {m1 / wall1:,.0f}/s ({wall1 / m1 * 1e3:.2f} ms each)")
    m2 = 200

    def control_poles():
        for i in range(m2):
            L = loop_tf(control, model, B[i], None if n[i] == 0 else f0[i], int(n[i]))
            control.poles(control.feedback(K[i] * L, 1))

    _, cpu2, wall2 = timed(control_poles)
    print(
        f"   python-control closed-loop poles only (no margin, no passivity): {m2 / wall2:,.0f}/s;"
        f" the batch is {M / wall / (m2 / wall2):.0f}x faster and computes every condition"
    )


if __name__ == "__main__":
    main()
