"""Fig. 21(c): which plant element makes the uncoupled ring-down cycle at K = 350, not at 150?

The paper's Phantom (Colonnese & Okamura, Sec. VI-B, Fig. 21(c)): T = 1 ms,
Delta = 1.5 mm (artificial), f0 = 30 Hz, n = 1, B = 0.2 Ns/m, no software
delay, struck by an impulse: a sustained uncoupled limit cycle at K = 350 N/m,
none at K = 150 N/m; (53) puts the onset at 309 N/m. The rigid model
(m = 94 g, b = 0.10 Ns/m, c = 0.11 N, Table IV) rings down and sticks inside
the zero interval at every K below its stability boundary (538 N/m).

For each candidate element (alone, then combined), over the physically
plausible range for a Phantom joint and a few implausible reference points,
this runs the registry's uncoupled limit-cycle trial
(:func:`hapticrig.experiments.limit_cycles.run_uncoupled_limit_cycle`, the
same detector as the validation) at K = 150 and 350 and prints: cycle or not,
amplitude [counts] and frequency [Hz] against the describing-function cycle
of Eq. (27) (12.1 Hz), and the linear stability boundary K_max of (21) with
the element (:func:`hapticrig.plant_relevance.stability_boundary`; above
350 N/m the loop is linearly stable at 350, so a cycle there is a
quantization limit cycle and not a linear instability bounded by the force
limit). "<<< pattern" marks a configuration that cycles at 350 and not at
150.

Run:  PYTHONPATH=python:build/NAME/python python tests/bench/bench_fig21c_search.py [--quick]
"""

from __future__ import annotations

import argparse
import itertools
import math
import time
from typing import Any

from hapticrig.device import device_model
from hapticrig.experiments import LawSpec
from hapticrig.experiments.limit_cycles import LimitCycleOptions, run_uncoupled_limit_cycle
from hapticrig.plant_relevance import stability_boundary

BASE = "sim://phantom?delta=0.0015&td=0"
B, F0, N = 0.2, 30.0, 1
KS = (150.0, 350.0)


def plausible(quick: bool) -> list[tuple[str, dict[str, float]]]:
    """Candidates within what identification could see on a Phantom joint."""
    out: list[tuple[str, dict[str, float]]] = [("rigid (Table IV)", {})]
    fs = (30, 60, 120) if quick else (15, 30, 60, 90, 120, 200)
    zs = (0.02, 0.1) if quick else (0.01, 0.03, 0.1)
    rs = (0.3, 0.8) if quick else (0.2, 0.5, 0.8, 0.9)
    for f, z, r in itertools.product(fs, zs, rs):
        out.append(("mode", {"mode_f_hz": f, "mode_zeta": z, "mode_mass_ratio": r}))
    for a in (500, 1000, 3000) if quick else (300, 500, 700, 1000, 2000, 5000):
        out.append(("amplifier lag", {"amp_bw_hz": a}))
    for cs in (0.15, 0.22) if quick else (0.13, 0.15, 0.18, 0.22):
        out.append(("stiction", {"c_static": cs}))
    for j in (0.01, 0.035) if quick else (0.005, 0.01, 0.02, 0.035, 0.05):
        out.append(("encoder jitter", {"enc_jitter_counts": j, "seed": 7}))
    combos = (
        (60, 0.03, 0.8, 1000, 0.18, 0.035),
        (30, 0.02, 0.9, 700, 0.22, 0.035),
        (120, 0.05, 0.5, 500, 0.15, 0.02),
    )
    for f, z, r, a, cs, j in combos:
        out.append(
            (
                "all four",
                {
                    "mode_f_hz": f,
                    "mode_zeta": z,
                    "mode_mass_ratio": r,
                    "amp_bw_hz": a,
                    "c_static": cs,
                    "enc_jitter_counts": j,
                    "seed": 7,
                },
            )
        )
    return out


def implausible() -> list[tuple[str, dict[str, float]]]:
    """Reference points outside what a Phantom shows (why they are out: see the label)."""
    return [
        ("no friction c = 0 (Table IV: 0.11 +- 0.04 N)", {"c": 0.0}),
        ("c = 0.005 N (5 % of Table IV)", {"c": 0.005}),
        ("amplifier lag 50 Hz (current loop is kHz)", {"amp_bw_hz": 50}),
        ("jitter 0.2 counts = 5.7 encoder counts", {"enc_jitter_counts": 0.2, "seed": 7}),
        ("delay td = 2 ms (Fig. 20 fits td = 5 ms exactly)", {"td": 0.002}),
    ]


def uri(keys: dict[str, float]) -> str:
    return BASE + "".join(f"&{k}={v}" for k, v in keys.items())


def trial(device: str, K: float, options: LimitCycleOptions) -> str:
    try:
        r = run_uncoupled_limit_cycle(device, K, B, F0, N, options)
    except (ValueError, RuntimeError) as exc:  # stopped by the loop's safety: say so
        return f"stopped ({str(exc)[-60:]})"
    if not r.limit_cycle:
        return "no cycle"
    return f"CYCLE {r.amplitude_counts:.2f} cnt {r.frequency_hz:.1f} Hz"


def cycles(text: str) -> bool:
    return text.startswith("CYCLE")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="a coarse grid (about 1 minute)")
    ap.add_argument(
        "--impulse",
        type=float,
        nargs="+",
        default=[0.3, 1.0],
        help="impulse velocities v0 [m/s] (default 0.3 1.0)",
    )
    args = ap.parse_args()
    law = LawSpec("spring-damper", K=350.0, B=B, f0=F0, n=N)
    rows: list[tuple[Any, ...]] = []
    t0 = time.perf_counter()
    print(f"{'element':<44} {'keys':<70} v0   K_max(21)  K=150 | K=350")
    groups = [(False, c) for c in plausible(args.quick)] + [(True, c) for c in implausible()]
    for is_ref, (label, keys) in groups:
        device = uri(keys)
        model = device_model(device)
        k_max = stability_boundary(model, law, mode=True, amp=True)
        for v0 in args.impulse:
            opts = LimitCycleOptions(impulse_velocity_m_s=v0)
            at = [trial(device, K, opts) for K in KS]
            hit = not cycles(at[0]) and cycles(at[1])
            rows.append((is_ref, label, hit, k_max))
            shown = "&".join(f"{k}={v:g}" for k, v in keys.items()) or "-"
            mark = "  <<< pattern" if hit else ""
            if hit:
                natural = uri({**keys, "delta": 5.25e-5})
                nat = [trial(natural, K, opts) for K in KS]
                mark += f"; at the natural Delta = 52.5 um: {nat[0]} | {nat[1]}"
            print(
                f"{('[ref] ' if is_ref else '') + label:<44} {shown:<70} {v0:<4g} "
                f"{k_max:8.1f}   {at[0]} | {at[1]}{mark}",
                flush=True,
            )
    hits = [r for r in rows if r[2] and not r[0]]
    ref_hits = [r for r in rows if r[2] and r[0]]
    print(
        f"\n{len(rows)} (configuration, impulse) pairs in {time.perf_counter() - t0:.0f} s; "
        f"plausible ones with the Fig. 21(c) pattern: {len(hits)}; reference points: "
        f"{len(ref_hits)} ({', '.join(sorted({r[1] for r in ref_hits})) or 'none'})"
    )
    lin = [r for r in hits if math.isfinite(r[3]) and r[3] < 350.0]
    if lin:
        print(f"of those, {len(lin)} are linearly unstable at 350 N/m (K_max(21) < 350)")


if __name__ == "__main__":
    main()
