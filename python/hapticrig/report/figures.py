"""The report's figures, each drawn from typed demo results into a PNG.

Matplotlib is imported lazily with the non-interactive Agg backend; each
function saves to ``path`` and returns it.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from .._core import DeviceModel
from .results import Fig20, Fig21, ForceHistory, ImpulseRun

__all__ = [
    "boundary_bands",
    "plot_fig20",
    "plot_fig21",
    "plot_histories",
    "plot_impulse_run",
    "plot_model",
    "plot_regions",
]

_PARAMETERS = (
    ("m_kg", "m_std_kg", "m [kg]"),
    ("b_Ns_per_m", "b_std_Ns_per_m", "b [Ns/m]"),
    ("c_N", "c_std_N", "c [N]"),
)


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig: Any, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    _pyplot().close(fig)
    return path


def plot_model(model: dict[str, Any], truth: dict[str, Any] | None, path: Path) -> Path:
    """Identified m [kg], b [Ns/m], c [N] with ±2σ over trials; dashed: the truth."""
    plt = _pyplot()
    fig, axes = plt.subplots(1, 3, figsize=(9, 2.8))
    for ax, (key, std, label) in zip(axes, _PARAMETERS, strict=True):
        s = float(model.get(std) or 0.0)
        ax.errorbar([0], [float(model[key])], yerr=[2 * s], fmt="o", capsize=4, label="±2σ")
        if truth:
            ax.axhline(float(truth[key]), color="k", ls="--", lw=1, label="true")
        ax.set_xticks([])
        ax.set_title(label)
        ax.grid(True, alpha=0.3)
    axes[0].legend(fontsize=7)
    return _save(fig, path)


_BANDED = (
    ("uncoupled_stability", "k", "uncoupled stability (21)"),
    ("quantization_passivity", "g", "quantization passivity (44)"),
    ("malicious_touch", "m", "no malicious LC (52)"),
)


def boundary_bands(
    model: DeviceModel,
    f0: float,
    n: int,
    Bs: np.ndarray,
    *,
    draws: int = 40,
    quantiles: tuple[float, float] = (0.05, 0.95),
    seed: int = 0,
) -> dict[str, tuple[np.ndarray, np.ndarray]] | None:
    """Quantile bands [N/m] of the K-B boundaries over the model's uncertainty.

    ``draws`` devices are drawn from the model's parameter uncertainty
    (:func:`hapticrig.analysis.uncertainty.parameter_uncertainty`); for each
    boundary of ``_BANDED`` (uncoupled stability, quantization passivity, malicious
    touch) the ``quantiles`` over the draws at every B [Ns/m] are returned as
    ``{name: (low, high)}``. None when the model records no uncertainty.
    """
    from ..analysis.boundaries import boundary_curves
    from ..analysis.uncertainty import parameter_uncertainty, perturbed_model

    try:
        unc = parameter_uncertainty(model)
    except ValueError:
        return None
    w, v = np.linalg.eigh(unc.covariance)
    root = v * np.sqrt(np.clip(w, 0.0, None))
    thetas = unc.mean + np.random.default_rng(seed).standard_normal((draws, w.size)) @ root.T
    curves = {name: [] for name, _, _ in _BANDED}
    for theta in thetas:
        m = perturbed_model(model, dict(zip(unc.parameters, theta, strict=True)))
        c = boundary_curves(m, f0, n, Bs, only=curves)
        for name in curves:
            curves[name].append(np.asarray(getattr(c, name), dtype=float))
    out = {}
    for name, rows in curves.items():
        arr = np.array(rows)
        arr = np.where(np.isfinite(arr), arr, np.nan)
        with np.errstate(all="ignore"):
            lo, hi = (
                np.nanquantile(arr, quantiles[0], axis=0),
                np.nanquantile(arr, quantiles[1], axis=0),
            )
        out[name] = (lo, hi)
    return out


def plot_regions(
    model: DeviceModel, env: dict[str, Any], path: Path, *, band_draws: int = 20
) -> Path:
    """K-B boundaries at the envelope's recommended (f0, n), its cells shaded, its gains marked.

    When the model records its uncertainty the boundaries are drawn as 5-95 % bands
    over ``band_draws`` devices drawn from it (:func:`boundary_bands`), and the
    recommended gains of a confidence-basis envelope are labelled with their
    probability.
    """
    from ..analysis.boundaries import boundary_curves

    plt = _pyplot()
    rec = env.get("recommended") or {}
    f0 = rec.get("f0_Hz") or env["regions"][0]["f0_Hz"][0]
    n = int(rec.get("n") or env["regions"][0]["n"])
    B_top = max(2.0, 1.5 * float(rec.get("B_Ns_per_m", 1.0)))
    Bs = np.linspace(0.0, B_top, 30)
    c = boundary_curves(model, f0, n, Bs)
    fig, ax = plt.subplots(figsize=(6.5, 4.2))
    ax.plot(c.uncoupled_stability, Bs, "k-", label="uncoupled stability (21)")
    ax.plot(c.sampled_data_passivity, Bs, "b--", label="passivity (13)")
    ax.plot(c.quantization_passivity, Bs, "g-", label="quantization passivity (44)")
    ax.plot(c.malicious_touch, Bs, "m-.", label="no malicious LC (52)")
    bands = boundary_bands(model, f0, n, Bs, draws=band_draws) if band_draws > 0 else None
    for name, color, _label in _BANDED if bands else ():
        lo, hi = bands[name]
        ax.fill_betweenx(Bs, lo, hi, color=color, alpha=0.15, lw=0)
    if bands:
        ax.plot([], [], color="0.6", lw=6, alpha=0.4, label="5-95 % over the model's uncertainty")
    for r in env["regions"]:
        if r["n"] == n and r["f0_Hz"][0] <= f0 <= r["f0_Hz"][1]:
            b0, b1 = r["B_Ns_per_m"]
            ax.fill_betweenx([b0, b1], 0, r["K_N_per_m"][1], color="tab:orange", alpha=0.25)
    if rec:
        prob = rec.get("probability")
        label = "exported gains" + (f" (stable with P = {prob:g})" if prob is not None else "")
        ax.plot(rec["K_N_per_m"], rec["B_Ns_per_m"], "r*", ms=14, label=label)
        ax.plot(
            rec["stiffest_K_N_per_m"],
            rec["B_Ns_per_m"],
            "rx",
            ms=9,
            label=f"stiffest {rec.get('region', '')}",
        )
    top = np.nanmax(np.where(np.isfinite(c.uncoupled_stability), c.uncoupled_stability, np.nan))
    ax.set_xlim(0, 1.1 * float(top))
    ax.set_xlabel("K [N/m]")
    ax.set_ylabel("B [Ns/m]")
    ax.set_title(f"K-B regions, f0 = {f0:.4g} Hz, n = {n} (shaded: envelope cells)", fontsize=9)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7)
    return _save(fig, path)


def plot_fig20(fig20: Fig20, path: Path) -> Path:
    """Fig. 20: measured K_max (circles) against the identified-model predictions at the
    same settings (friction-corrected: dashed with crosses; Inequality (21): thin line)."""
    plt = _pyplot()
    rows = fig20.rows
    orders = sorted({r.n for r in rows})
    cutoffs = sorted({r.f0 for r in rows})
    fig, axes = plt.subplots(1, len(orders), figsize=(4.2 * len(orders), 3.8), squeeze=False)
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for ax, n in zip(axes[0], orders, strict=True):
        for i, f0 in enumerate(cutoffs):
            col = colours[i % len(colours)]
            pts = sorted((r for r in rows if r.n == n and r.f0 == f0), key=lambda r: r.B)
            if not pts:
                continue
            B = [r.B for r in pts]
            ax.plot(B, [r.predicted_identified_linear for r in pts], "-", color=col, lw=0.8)
            ax.plot(B, [r.predicted_identified_friction for r in pts], "x--", color=col)
            ax.plot(
                B, [r.measured_K_max for r in pts], "o", color=col, mfc="none", label=f"{f0:g} Hz"
            )
        ax.set_title(f"n = {n}")
        ax.set_xlabel("B [Ns/m]")
        ax.set_ylabel("K_max [N/m]")
        ax.grid(True, alpha=0.3)
    ax0 = axes[0][0]
    ax0.plot([], [], "k-", lw=0.8, label="(21), identified model")
    ax0.plot([], [], "kx--", label="friction-corrected, identified")
    ax0.plot([], [], "ko", mfc="none", label="measured")
    ax0.legend(fontsize=7)
    fig.suptitle(
        f"Uncoupled stability boundaries on {fig20.device} "
        f"(impulse v0 = {fig20.impulse_velocity_m_s:g} m/s)",
        fontsize=9,
    )
    return _save(fig, path)


def plot_fig21(model: DeviceModel, fig21: Fig21, path: Path) -> Path:
    """Fig. 21(a): the onsets (52), (53) of ``model`` against B, measured onsets as circles."""
    from ..experiments.plotting import plot_quantization_boundaries

    mal = [(r.B, r.measured_onset_K) for r in fig21.malicious]
    fig = plot_quantization_boundaries(model, fig21.f0, fig21.n, malicious=mal, path=path)
    _pyplot().close(fig)
    return path


def plot_histories(items: list[ForceHistory], path: Path, title: str) -> Path:
    """Fig. 21(b), (c): the last 0.1 s of actuator force [N] of each trial."""
    from ..experiments.plotting import plot_force_histories

    fig = plot_force_histories(items, path, window_s=0.1, title=title)
    _pyplot().close(fig)
    return path


def plot_impulse_run(ir: ImpulseRun, path: Path) -> Path:
    """Position [mm] and force [N] of the gains under repeated impulses, with the verdict."""
    plt = _pyplot()
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(8, 4), sharex=True)
    a1.plot(ir.t, 1e3 * np.asarray(ir.x_hat, dtype=float), lw=0.8)
    a1.set_ylabel("x_hat [mm]")
    a2.plot(ir.t, ir.F_a, lw=0.8)
    a2.set_ylabel("F_a [N]")
    a2.set_xlabel("t [s]")
    verdict = "unstable" if ir.unstable else "stable"
    cyc = "limit cycle" if ir.limit_cycle else "no limit cycle"
    a1.set_title(
        f"K = {ir.K:.4g} N/m, B = {ir.B:.3g} Ns/m, f0 = {ir.f0:.3g} Hz, n = {ir.n}: "
        f"{verdict}, {cyc}",
        fontsize=9,
    )
    for a in (a1, a2):
        a.grid(True, alpha=0.3)
    return _save(fig, path)
