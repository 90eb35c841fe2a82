"""Benchmark: the fast limits paths on devices with plant elements (issues 14 and 16).

Run:  PYTHONPATH=python:BUILD/python python tests/bench/bench_limits_elements.py [--rows N]

Prints, for the example device (Section III-E) rigid and with a 300 Hz amplifier
lag, an 80 Hz structural mode (zeta 0.05, handle ratio 0.3) and a 450 Hz mode
(zeta 0.01) with an 800 Hz lag, in one run on the same machine:
  1. ``stiffest`` on the paper grid: CPU time [s] and K_max of A1, B1, B2 [N/m];
  2. the global certified search at its defaults: CPU time [s], K_max and the
     proven gap of each region;
  3. ``classify_many`` on N random configurations: configurations per CPU second
     and per wall second, and how many rows were handed to the per-configuration
     path.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import hapticrig as hr
from hapticrig.analysis.batch import classify_many
from hapticrig.analysis.search import stiffest

EXAMPLE = dict(m=0.25, b=0.5, c=0.1, delta=5e-5, T=1e-3, td=3e-3)
ELEMENTS = {
    "rigid": {},
    "lag 300 Hz": dict(amp_bw_hz=300.0),
    "mode 80 Hz": dict(mode_f_hz=80.0, mode_zeta=0.05, mode_mass_ratio=0.3),
    "mode 450 Hz + lag 800 Hz": dict(
        mode_f_hz=450.0, mode_zeta=0.01, mode_mass_ratio=0.3, amp_bw_hz=800.0
    ),
}


def _timed(fn):
    c0, w0 = time.process_time(), time.perf_counter()
    out = fn()
    return out, time.process_time() - c0, time.perf_counter() - w0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rows", type=int, default=20000, help="configurations classified")
    args = ap.parse_args()
    rng = np.random.default_rng(1)
    N = args.rows
    K = np.exp(rng.uniform(0.0, np.log(3000.0), N))
    B = rng.uniform(0.0, 20.0, N)
    f0 = np.exp(rng.uniform(0.0, np.log(500.0), N))
    n = rng.integers(1, 5, N)
    for name, el in ELEMENTS.items():
        dev = hr.DeviceModel(name=name, **EXAMPLE, **el)
        stiffest(dev, grid="paper")  # warm the plant cache and imports
        grid, g_cpu, _w = _timed(lambda dev=dev: stiffest(dev, grid="paper"))
        cont, c_cpu, c_wall = _timed(lambda dev=dev: stiffest(dev))
        classify_many(dev, K[:100], B[:100], f0[:100], n[:100])
        arr, a_cpu, a_wall = _timed(lambda dev=dev: classify_many(dev, K, B, f0, n))
        gk = ", ".join(f"{r} {o.K_max:.1f}" for r, o in grid.regions.items())
        ck = ", ".join(
            f"{r} {o.K_max:.1f} (gap {o.certified_gap:.4f})" for r, o in cont.regions.items()
        )
        print(f"{name}:")
        print(f"  paper grid   {g_cpu:.3f} s CPU   {gk} N/m")
        print(f"  continuous   {c_cpu:.2f} s CPU ({c_wall:.2f} s wall)   {ck} N/m")
        print(
            f"  classify     {N / a_cpu:,.0f} configurations per CPU s, {N / a_wall:,.0f} per "
            f"wall s, {int(arr.fallback.sum())} rows handed to the per-configuration path"
        )


if __name__ == "__main__":
    main()
