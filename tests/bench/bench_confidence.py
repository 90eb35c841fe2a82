"""The cost of ``--confidence`` over the nominal search, and how close each method is.

Prints, for the Phantom identified on the simulator (2 trials, segment bootstrap),

1. ``hapticrig limits`` work: the nominal stiffest-B1 search (Table I grid, n = 1..3,
   and the default global certified search) and, at the grid optimum, the confident
   limit at P = 0.99 by the ellipsoid and by the sampling method, with time,
   exact-limit evaluations and the ratios to the nominal searches, against a
   brute-force 1 % quantile of 3000 draws;
2. ``hapticrig export-gains`` work: the B1 envelope (n = 2, the default edges) on the
   margin basis and on the confidence basis (ellipsoid), time and ratio.

Times are CPU seconds of this process (``time.process_time``): the machine is shared.

Run:  PYTHONPATH=python:build/NAME/python python tests/bench/bench_confidence.py
      [--duration 3] [--draws 3000]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from hapticrig.analysis import stiffest
from hapticrig.analysis.region_limits import region_k_limit
from hapticrig.analysis.uncertainty import confident_k_max, sample_k_max
from hapticrig.envelope_export import export_region_envelope
from hapticrig.identify import identify, make_excitation_options


def _b1(m, B, f0, n):
    return region_k_limit(m, B, f0, n, "B1")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=3.0, help="record length per trial [s]")
    ap.add_argument("--draws", type=int, default=3000, help="brute-force draws")
    args = ap.parse_args()
    eo = make_excitation_options(duration_s=args.duration, trials=2, force_noise_N=0.02)
    model = identify(
        "sim://phantom", objective="l2", excitation_options=eo, fit_options={"bootstrap": 30}
    ).model("l2")
    print(
        f"model: m {model.m:.5g} kg, b {model.b:.4g} Ns/m, c {model.c:.4g} N; "
        f"sigma {np.round(model.uncertainty['std'], 6).tolist()}"
    )

    t0 = time.process_time()
    best = stiffest(model, regions=("B1",), orders=(1, 2, 3), grid="paper").regions["B1"]
    t_nom = time.process_time() - t0
    B, f0, n = float(best.B), float(best.f0), int(best.n)
    t0 = time.process_time()
    glob = stiffest(model, regions=("B1",), orders=(1, 2, 3)).regions["B1"]
    t_glob = time.process_time() - t0
    print(
        f"\n1. limits: nominal B1 search {t_nom:.3f} s -> K_max {best.K_max:.1f} N/m at "
        f"B {B:.3g} Ns/m, f0 {f0:g} Hz, n {n}"
    )
    print(f"   nominal B1 global certified search {t_glob:.3f} s -> K_max {glob.K_max:.1f} N/m")
    brute = sample_k_max(_b1, model, B, f0, n, draws=args.draws, seed=99)
    q = float(np.quantile(brute, 0.01))
    print(f"   brute force ({args.draws} draws): 1 % quantile {q:.1f} N/m")
    print(
        f"   {'method':<10}{'K_conf N/m':>12}{'/quantile':>11}{'evals':>7}{'time s':>9}"
        f"{'x grid':>8}{'x global':>10}"
    )
    for method in ("ellipsoid", "sampling"):
        t0 = time.process_time()
        lim = confident_k_max(_b1, model, B, f0, n, confidence=0.99, method=method)
        dt = time.process_time() - t0
        print(
            f"   {method:<10}{lim.K_confident:12.1f}{lim.K_confident / q:11.3f}"
            f"{lim.evaluations:7d}{dt:9.3f}{dt / t_nom:8.2f}{dt / t_glob:10.3f}"
        )

    print("\n2. export-gains B1, n = 2, default edges:")
    times = {}
    for basis, kw in (
        ("margin 0.8", {"margin": 0.8}),
        ("confidence 0.99", {"margin": 1.0, "confidence": 0.99}),
    ):
        t0 = time.process_time()
        env = export_region_envelope(model, "B1", orders=(2,), **kw)
        times[basis] = time.process_time() - t0
        rec = env["recommended"]
        worst = max(r["certification"]["tolerance_rel"] for r in env["regions"])
        print(
            f"   {basis:<16} {times[basis]:7.2f} s  recommended K {rec['K_N_per_m']:.1f} N/m "
            f"({len(env['regions'])} cells, worst certified tolerance {worst:.3f})"
        )
    print(f"   confidence / margin time: {times['confidence 0.99'] / times['margin 0.8']:.1f} x")


if __name__ == "__main__":
    main()
