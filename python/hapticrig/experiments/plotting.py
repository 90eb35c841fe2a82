"""Figures like the paper's Figs. 20 and 21 from experiment results.

* :func:`plot_stability_boundaries` (Fig. 20): measured uncoupled K_max
  against B, one panel per filter order, one colour per cut-off, with the
  linear boundary (21) and the friction-corrected boundary at the impulse's
  amplitude as curves.
* :func:`plot_quantization_boundaries` (Fig. 21(a)): the onsets of (52) and
  (53) against B, with measured malicious and uncoupled onsets as markers.
* :func:`plot_force_histories` (Fig. 21(b), (c)): actuator force against
  time for trials with and without a limit cycle.

Matplotlib is imported lazily with the non-interactive Agg backend, so the
functions work headless; each returns the figure and saves it when given a path.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import Any

import numpy as np

from ..analysis.quantization import malicious_k_max, uncoupled_lc_k_max
from ..analysis.stability import uncoupled_k_max
from .impulse_amplitude import friction_corrected_boundary

__all__ = ["plot_force_histories", "plot_quantization_boundaries", "plot_stability_boundaries"]


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: str | os.PathLike[str] | None) -> None:
    if path is not None:
        fig.savefig(os.fspath(path), dpi=120, bbox_inches="tight")


def plot_stability_boundaries(
    model,
    results: Sequence[Any],
    path: str | os.PathLike[str] | None = None,
    *,
    n_curve: int = 25,
):
    """Fig. 20: measured K_max (markers) against the predicted boundaries (curves).

    Parameters
    ----------
    model : hapticrig.DeviceModel
        The device the results were measured on (for the curves).
    results : sequence of StabilityRampResult
    path : path-like, optional
        Where to save the figure (PNG by extension).
    n_curve : int
        Points per predicted curve.

    Returns
    -------
    matplotlib.figure.Figure
    """
    plt = _pyplot()
    orders = sorted({r.n for r in results})
    cutoffs = sorted({r.f0 for r in results}, key=lambda f: (f is None, f or 0.0))
    Bs = [r.B for r in results]
    b_grid = np.linspace(min(Bs), max(Bs), n_curve) if max(Bs) > min(Bs) else np.array(Bs[:1])
    v0 = results[0].impulse_velocity_m_s
    fig, axes = plt.subplots(1, len(orders), figsize=(4.2 * len(orders), 3.8), squeeze=False)
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for ax, n in zip(axes[0], orders, strict=True):
        for i, f0 in enumerate(cutoffs):
            col = colours[i % len(colours)]
            lin = [uncoupled_k_max(model, B, f0, n) for B in b_grid]
            ax.plot(b_grid, lin, "-", color=col)
            if float(model.c) > 0:
                fc = [
                    friction_corrected_boundary(model, B, f0, n, v0).k_max_N_per_m for B in b_grid
                ]
                ax.plot(b_grid, fc, "--", color=col)
            pts = [(r.B, r.measured_K_max) for r in results if r.n == n and r.f0 == f0]
            if pts:
                xb, yk = zip(*pts, strict=True)
                ax.plot(xb, yk, "o", color=col, mfc="none", label=f"f0 = {f0:g} Hz")
        ax.set_title(f"n = {n}")
        ax.set_xlabel("B [Ns/m]")
        ax.set_ylabel("K_max [N/m]")
        ax.grid(True, alpha=0.3)
    ax0 = axes[0][0]
    ax0.plot([], [], "k-", label="(21), linear")
    if float(model.c) > 0:
        ax0.plot([], [], "k--", label="friction-corrected")
    ax0.plot([], [], "ko", mfc="none", label="measured")
    ax0.legend(fontsize=7)
    fig.suptitle(
        f"Uncoupled stability boundaries ({model.name or 'device'}: T = {model.T:g} s, "
        f"td = {model.td:g} s, c = {model.c:g} N, impulse v0 = {v0:g} m/s)",
        fontsize=9,
    )
    fig.tight_layout()
    _save(fig, path)
    return fig


def plot_quantization_boundaries(
    model,
    f0: float | None,
    n: int,
    *,
    malicious: Sequence[tuple[float, float]] = (),
    uncoupled: Sequence[tuple[float, float]] = (),
    B_max: float | None = None,
    path: str | os.PathLike[str] | None = None,
    ax=None,
):
    """Fig. 21(a): onsets (52) and (53) against B, measured onsets as markers.

    Parameters
    ----------
    model : hapticrig.DeviceModel
    f0 : float or None
        Cut-off [Hz].
    n : int
        Filter order.
    malicious, uncoupled : sequence of (B, K_onset)
        Measured onsets [Ns/m, N/m] (NaN K: none found on the grid).
    B_max : float, optional
        Right end of the B axis [Ns/m].
    path : path-like, optional
    ax : matplotlib axes, optional
        Draw into these instead of a new figure.

    Returns
    -------
    matplotlib.figure.Figure
    """
    plt = _pyplot()
    if ax is None:
        fig, ax = plt.subplots(figsize=(5, 4))
    else:
        fig = ax.figure
    Bs = [b for b, _ in list(malicious) + list(uncoupled)]
    top = B_max if B_max is not None else (max(Bs) if Bs else 0.5) * 1.1 or 0.5
    grid = np.linspace(0.0, top, 50)
    ax.plot(grid, [malicious_k_max(model, B, f0, n) for B in grid], "-", label="(52) malicious")
    ax.plot(grid, [uncoupled_lc_k_max(model, B, f0, n) for B in grid], "-", label="(53) uncoupled")
    if malicious:
        b, k = zip(*malicious, strict=True)
        ax.plot(b, k, "o", mfc="none", label="measured malicious onset")
    if uncoupled:
        b, k = zip(*uncoupled, strict=True)
        ax.plot(b, k, "s", mfc="none", label="measured uncoupled onset")
    ax.set_xlabel("B [Ns/m]")
    ax.set_ylabel("K [N/m]")
    ax.set_ylim(bottom=0)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7)
    ax.set_title(
        f"Quantization-error boundaries (f0 = {f0} Hz, n = {n}, delta = {model.delta:g} m)",
        fontsize=9,
    )
    _save(fig, path)
    return fig


def plot_force_histories(
    results: Sequence[Any],
    path: str | os.PathLike[str] | None = None,
    *,
    window_s: float = 0.1,
    title: str = "",
):
    """Fig. 21(b)/(c): the last ``window_s`` of actuator force of each trial.

    Parameters
    ----------
    results : sequence of LimitCycleResult or MaliciousTouchResult
        Run with ``keep_record=True``.
    path : path-like, optional
    window_s : float
        Length of the time window shown [s].
    title : str
        Figure title.

    Returns
    -------
    matplotlib.figure.Figure
    """
    plt = _pyplot()
    fig, axes = plt.subplots(1, len(results), figsize=(4 * len(results), 3), squeeze=False)
    for ax, r in zip(axes[0], results, strict=True):
        if r.t is None:
            raise ValueError("plot_force_histories needs results run with keep_record=True")
        t = np.asarray(r.t)
        keep = t >= t[-1] - window_s
        ax.step(t[keep], np.asarray(r.F_a)[keep], where="post", lw=0.8)
        verdict = "limit cycle" if r.limit_cycle else "no limit cycle"
        ax.set_title(f"K = {r.K:g} N/m, B = {r.B:g}: {verdict}", fontsize=8)
        ax.set_xlabel("t [s]")
        ax.set_ylabel("F_a [N]")
        ax.grid(True, alpha=0.3)
    if title:
        fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    _save(fig, path)
    return fig
