"""Identification speed against accuracy, and Ceres against scipy.optimize.least_squares.

Prints, for the simulated Phantom (m = 94 g, b = 0.10 Ns/m, c = 0.11 N,
sticking friction, 5 mN unrecorded force noise, chirp 2-20 Hz, 0.5 N):

1. error against time when varying substeps, segment length, record length,
   friction smoothing eps and objective (one knob at a time from the
   defaults), at Delta = 52.5 um, plus the segment length at Delta = 1.5 mm;
   errors are the RMS over trials of the relative error of each parameter,
   and the bias (mean relative error) in brackets;
2. the same output-error model (multiple shooting, c tanh(v/eps) friction,
   same segments, substeps, eps and warm start) fitted with
   scipy.optimize.least_squares (trf, 2-point Jacobian with the block
   sparsity given), in the same run, with the time ratio.

Run:  PYTHONPATH=python:build/NAME/python python tests/bench/bench_identify.py [--trials N]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from hapticrig._core import (
    FitOptions,
    IdentificationRecord,
    fit_record,
    run_excitation,
)
from scipy.optimize import least_squares
from scipy.sparse import lil_matrix

from hapticrig.identify import make_excitation_options
from hapticrig.model import calibration_dir

TRUTH = np.array([0.094, 0.10, 0.11])


def records(delta: float, trials: int, duration: float = 10.0) -> list[IdentificationRecord]:
    eo = make_excitation_options(
        duration_s=duration, trials=trials, force_noise_N=0.005, rest_s=0.5
    )
    uri = f"sim://phantom?m=0.094&b=0.1&c=0.11&delta={delta}"
    run, _ = run_excitation(uri, eo, str(calibration_dir()))
    return list(run.records)


def options(**kw: object) -> FitOptions:
    o = FitOptions()
    o.compute_covariance = False
    for k, v in kw.items():
        setattr(o, k, v)
    return o


def sweep_row(label: str, recs: list[IdentificationRecord], o: FitOptions) -> None:
    est, secs = [], []
    for r in recs:
        f = fit_record(r, o)
        est.append([f.estimate.m, f.estimate.b, f.estimate.c])
        secs.append(f.summary.fit_seconds)
    rel = (np.array(est) - TRUTH) / TRUTH
    rms = 100 * np.sqrt(np.mean(rel**2, axis=0))
    bias = 100 * np.mean(rel, axis=0)
    cells = "  ".join(f"{rms[i]:6.3f} ({bias[i]:+6.3f})" for i in range(3))
    print(f"  {label:<26} {1e3 * np.mean(secs):8.1f}   {cells}")


def header(title: str) -> None:
    print(f"\n{title}")
    print(
        f"  {'setting':<26} {'time ms':>8}   {'m err % (bias)':>16}  "
        f"{'b err %':>16}  {'c err %':>16}"
    )


# --- scipy reference: the same output-error model in numpy ------------------


def simulate(theta, x0, v0, force, k0, length, substeps, period, eps):
    """All segments at once: x[seg, i] for i = 0..length-1 (delay 0)."""
    m, b, c = theta
    h = period / substeps
    x = x0.copy()
    v = v0.copy()
    out = np.empty((len(k0), length))
    out[:, 0] = x
    for i in range(length - 1):
        u = force[k0 + i]
        for _ in range(substeps):  # Heun, as output_error_model.h
            a0 = (u - b * v - c * np.tanh(v / eps)) / m
            vp = v + a0 * h
            a1 = (u - b * vp - c * np.tanh(vp / eps)) / m
            x = x + v * h + (2.0 * a0 + a1) * (h * h / 6.0)
            v = v + (a0 + a1) * (0.5 * h)
        out[:, i + 1] = x
    return out


def scipy_fit(rec: IdentificationRecord, ceres_fit, substeps: int, eps: float):
    y = rec.position
    force = rec.force
    period = rec.period
    length = ceres_fit.segment_length_samples
    nseg = ceres_fit.num_segments
    k0 = ceres_fit.first_sample + length * np.arange(nseg)
    unit = rec.delta
    # Same warm start: the equation-error estimate; states from smoothed data.
    w = ceres_fit.warm_start
    kern = np.exp(-0.5 * (np.arange(-12, 13) / 3.0) ** 2)
    kern /= kern.sum()
    ys = np.convolve(y, kern, mode="same")
    vs = np.gradient(ys, period)
    p0 = np.concatenate([[w.m, max(w.b, 0.0), max(w.c, 0.0)], ys[k0], vs[k0]])
    rows = nseg * length
    ymat = y[k0[:, None] + np.arange(length)[None, :]]

    def residual(p):
        xh = simulate(
            p[:3], p[3 : 3 + nseg], p[3 + nseg :], force, k0, length, substeps, period, eps
        )
        return ((ymat - xh) / unit).ravel()

    sparsity = lil_matrix((rows, 3 + 2 * nseg), dtype=int)
    sparsity[:, :3] = 1
    for s in range(nseg):
        sparsity[s * length : (s + 1) * length, 3 + s] = 1
        sparsity[s * length : (s + 1) * length, 3 + nseg + s] = 1
    lower = np.full(3 + 2 * nseg, -np.inf)
    lower[:3] = [1e-9, 0.0, 0.0]
    p0[:3] = np.maximum(p0[:3], lower[:3] + 1e-12)
    t0 = time.perf_counter()
    sol = least_squares(
        residual,
        p0,
        jac="2-point",
        jac_sparsity=sparsity,
        bounds=(lower, np.inf),
        method="trf",
        x_scale="jac",
        ftol=1e-7,
        xtol=1e-8,
    )
    return sol.x[:3], time.perf_counter() - t0, sol.nfev


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=4, help="trials per setting (default 4)")
    ap.add_argument("--scipy-only", action="store_true", help="only the Ceres/scipy comparison")
    args = ap.parse_args()
    n = args.trials
    fine = records(5.25e-5, n)
    if not args.scipy_only:
        sweeps(fine, n)
    compare_scipy(fine, n)


def sweeps(fine: list[IdentificationRecord], n: int) -> None:
    default = options()
    f0 = fit_record(fine[0], default)
    limit = f0.epsilon_limit_m_s
    print(
        f"simulated Phantom, {n} trials of 10 s at 1 kHz; defaults: {f0.substeps} substeps, "
        f"segments {f0.segment_length_samples} samples, eps {f0.epsilon_m_s:.3g} m/s "
        f"(limit c h/2m = {limit:.3g} m/s)"
    )

    header("Delta = 52.5 um, substeps S (eps auto = 2 x limit at each S)")
    for s in (1, 2, 4, 8):
        sweep_row(f"S = {s}", fine, options(substeps=s))
    header("Delta = 52.5 um, segment length")
    for seg in (0.05, 0.1, 0.25, 0.5, 1.0):
        sweep_row(f"segment {seg:g} s", fine, options(segment_length_s=seg))
    header("Delta = 52.5 um, friction smoothing eps (default S)")
    for k in (1.25, 2.0, 4.0, 16.0):
        sweep_row(f"eps = {k:g} x limit", fine, options(friction_epsilon_m_s=k * limit))
    header("Delta = 52.5 um, objective")
    for obj in ("l2", "l1"):
        sweep_row(obj, fine, options(objective=obj))
    sweep_row("l2 + covariance", fine, options(compute_covariance=True))
    sweep_row("l1 + covariance", fine, options(objective="l1", compute_covariance=True))
    sweep_row(
        "l2 + covariance + 20 boot", fine, options(compute_covariance=True, bootstrap_resamples=20)
    )
    header("Delta = 52.5 um, record length")
    for dur in (2.5, 5.0, 10.0, 20.0):
        sweep_row(f"{dur:g} s", records(5.25e-5, n, dur), options())
    coarse = records(1.5e-3, n)
    header("Delta = 1.5 mm, segment length (auto picks ~0.5 s here)")
    for seg in (0.1, 0.25, 0.5, 1.0, 0.0):
        label = "auto" if seg == 0.0 else f"segment {seg:g} s"
        sweep_row(label, coarse, options(segment_length_s=seg))
    for obj in ("l2", "l1"):
        sweep_row(f"{obj} (auto segments)", coarse, options(objective=obj))


def compare_scipy(fine: list[IdentificationRecord], n: int) -> None:
    print("\nCeres vs scipy.optimize.least_squares, same model/segments/eps/warm start (l2)")
    print(
        f"  {'trial':<6} {'Ceres ms':>9} {'scipy ms':>9} {'ratio':>6} {'nfev':>5}   "
        f"{'Ceres m, b, c err %':>24}   {'scipy m, b, c err %':>24}"
    )
    ratios = []
    for i, rec in enumerate(fine[: min(n, 3)]):
        cf = fit_record(rec, options())
        th, secs, nfev = scipy_fit(rec, cf, cf.substeps, cf.epsilon_m_s)
        ce = 100 * (np.array([cf.estimate.m, cf.estimate.b, cf.estimate.c]) - TRUTH) / TRUTH
        se = 100 * (th - TRUTH) / TRUTH
        ratio = secs / cf.summary.fit_seconds
        ratios.append(ratio)
        print(
            f"  {i + 1:<6} {1e3 * cf.summary.fit_seconds:9.1f} {1e3 * secs:9.1f} {ratio:6.1f} "
            f"{nfev:5d}   {ce[0]:+7.3f} {ce[1]:+7.2f} {ce[2]:+7.2f}   "
            f"{se[0]:+7.3f} {se[1]:+7.2f} {se[2]:+7.2f}"
        )
    print(f"  scipy / Ceres time ratio: {np.mean(ratios):.1f} (mean)")


if __name__ == "__main__":
    main()
