"""Boundary curves in the K-B plane (Figs. 7, 9, 10, 13, 14, 17, 18) as arrays and PNG plots.

For a filter (f0, n) each curve is K_max(B) of one condition: uncoupled
stability (21), sampled-data passivity (13), quantization-error passivity (44),
no malicious-touch (52) and no uncoupled (53) limit cycles, and optionally
coupled stability with given human impedances (Fig. 10). Regions lie *under*
the curves. :func:`region_envelope` gives Fig. 7: for each B, the largest K in
a region over a grid of cut-offs and orders.
"""

from __future__ import annotations

from collections.abc import Collection, Sequence
from pathlib import Path
from typing import NamedTuple

import numpy as np

from .batch import uncoupled_k_max_many
from .passivity import DEFAULT_N_THETA, passivity_k_interval
from .plant import HumanImpedance, plant_elements
from .quantization import malicious_k_max, quantization_passive_k_max, uncoupled_lc_k_max
from .regions import parse_region
from .search import PAPER_GRID, SearchGrid, _grid_k_stab, _grid_passive_hi, _grid_quant_hi
from .stability import DEFAULT_TOLERANCES, coupled_k_max, uncoupled_k_max

__all__ = [
    "CURVES",
    "BoundaryCurves",
    "boundary_curves",
    "plot_boundaries",
    "plot_region_envelope",
    "region_envelope",
]


class BoundaryCurves(NamedTuple):
    """K_max [N/m] of each condition against B [Ns/m] for one filter.

    Attributes
    ----------
    B : numpy.ndarray
    uncoupled_stability, sampled_data_passivity, quantization_passivity,
    malicious_touch, uncoupled_limit_cycles : numpy.ndarray
    coupled : dict of str to numpy.ndarray
        Coupled-stability K_max per named human impedance.
    f0 : float or None
    n : int
    convention : str
    """

    B: np.ndarray
    uncoupled_stability: np.ndarray
    sampled_data_passivity: np.ndarray
    quantization_passivity: np.ndarray
    malicious_touch: np.ndarray
    uncoupled_limit_cycles: np.ndarray
    coupled: dict[str, np.ndarray]
    f0: float | None
    n: int
    convention: str


CURVES = (
    "uncoupled_stability",
    "sampled_data_passivity",
    "quantization_passivity",
    "malicious_touch",
    "uncoupled_limit_cycles",
)


def boundary_curves(
    model,
    f0: float | None,
    n: int,
    B: Sequence[float] | np.ndarray,
    *,
    humans: dict[str, HumanImpedance] | None = None,
    convention: str = "abs",
    n_theta: int = DEFAULT_N_THETA,
    only: Collection[str] | None = None,
) -> BoundaryCurves:
    """K-B boundary curves for one filter (f0 [Hz], n) over damping values ``B`` [Ns/m].

    ``only`` names the curves to compute (of :data:`CURVES`); the others are NaN.
    Uncoupled stability (21) with a filter comes from the batch kernel
    (:func:`~hapticrig.analysis.batch.uncoupled_k_max_many`, node by node the same
    K_max as :func:`uncoupled_k_max`).
    """
    want = set(CURVES if only is None else only)
    if not want <= set(CURVES):
        raise ValueError(
            f"only: unknown curve(s) {sorted(want - set(CURVES))}; choose from {list(CURVES)}"
        )
    Bs = np.asarray(B, dtype=float)

    def curve(name: str, k_max) -> np.ndarray:
        if name not in want:
            return np.full(Bs.shape, np.nan)
        return np.array([k_max(b) for b in Bs])

    if "uncoupled_stability" in want and f0 is not None and int(n) >= 1:
        unc = uncoupled_k_max_many(model, Bs, np.full(Bs.shape, float(f0)), int(n))[0]
    else:
        unc = curve("uncoupled_stability", lambda b: uncoupled_k_max(model, b, f0, n))
    pas = curve(
        "sampled_data_passivity", lambda b: passivity_k_interval(model, b, f0, n, n_theta)[1]
    )
    qp = curve("quantization_passivity", lambda b: quantization_passive_k_max(model, b, f0, n))
    mal = curve("malicious_touch", lambda b: malicious_k_max(model, b, f0, n, convention))
    ulc = curve("uncoupled_limit_cycles", lambda b: uncoupled_lc_k_max(model, b, f0, n, convention))
    cpl = {
        name: np.array([coupled_k_max(model, b, f0, n, h) for b in Bs])
        for name, h in (humans or {}).items()
    }
    nn = 0 if f0 is None else int(n)
    return BoundaryCurves(Bs, unc, pas, qp, mal, ulc, cpl, f0, nn, convention)


def region_envelope(
    model,
    regions: Sequence[str] = ("A1", "B1", "B2"),
    B: Sequence[float] | None = None,
    f0: Sequence[float] | None = None,
    orders: Sequence[int] = (1, 2, 3, 4),
) -> dict[str, np.ndarray]:
    """For each B, the largest K in each region over the f0 grid and the orders (Fig. 7).

    Uses the grid bounds of the search (exact for the stability and quantization
    limits; passivity to the resolution of a 512-point frequency grid). A model with
    plant elements (mode, amplifier lag) is evaluated node by node with the general
    plant (:func:`uncoupled_k_max`, the (52)/(53) onsets with the lag's attenuation).
    """
    Bs = np.asarray(PAPER_GRID.B if B is None else B, dtype=float)
    fs = np.asarray(PAPER_GRID.f0 if f0 is None else f0, dtype=float)
    grid = SearchGrid(Bs, fs)
    out = {"B": Bs}
    general = not plant_elements(model).rigid
    if general:
        kst = {n: _nodes(lambda b, f, n=n: uncoupled_k_max(model, b, f, n), Bs, fs) for n in orders}
    else:
        kst = {n: _grid_k_stab(model, grid, n, DEFAULT_TOLERANCES) for n in orders}
    kpas = None
    for region in regions:
        stab, quant, conv = parse_region(region)
        env = np.zeros(Bs.size)
        for n in orders:
            s = kst[n]
            if stab == "A":
                if kpas is None:
                    kpas = {nn: _grid_passive_hi(model, grid, nn, 512) for nn in orders}
                s = np.minimum(s, np.maximum(kpas[n], 0.0))
            elif stab == "C":
                raise ValueError("region_envelope plots the stable regions A* and B* only")
            qh = (
                _node_quant_hi(model, Bs, fs, n, conv)
                if general
                else _grid_quant_hi(model, grid, n, conv)
            )
            val = np.minimum(s, qh[quant]) if quant < 4 else s
            env = np.maximum(env, np.max(val, axis=1))
        out[region] = env
    return out


def _nodes(fun, Bs: np.ndarray, fs: np.ndarray) -> np.ndarray:
    """fun(B, f0) on the (B, f0) grid, shape (len(B), len(f0))."""
    return np.array([[fun(float(b), float(f)) for f in fs] for b in Bs])


def _node_quant_hi(model, Bs, fs, n: int, convention: str) -> dict[int, np.ndarray]:
    """Upper ends of the (44), (52), (53) K-intervals per node (>= 0), general plant."""
    out = {}
    for q, fun in (
        (1, lambda b, f: quantization_passive_k_max(model, b, f, n)),
        (2, lambda b, f: malicious_k_max(model, b, f, n, convention)),
        (3, lambda b, f: uncoupled_lc_k_max(model, b, f, n, convention)),
    ):
        x = _nodes(fun, Bs, fs)
        out[q] = np.where(x > 0, x, 0.0)
    return out


def _axes():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.0, 4.5), dpi=120)
    return plt, fig, ax


def plot_boundaries(curves: BoundaryCurves, out: str | Path, title: str = "") -> Path:
    """Write the K-B boundary curves as a PNG (regions under the curves)."""
    plt, fig, ax = _axes()
    series = [
        ("uncoupled stability (21)", curves.uncoupled_stability, "k-"),
        ("sampled-data passivity (13)", curves.sampled_data_passivity, "b--"),
        ("quantization-error passivity (44)", curves.quantization_passivity, "g-"),
        (f"no malicious-touch LC (52, {curves.convention})", curves.malicious_touch, "m-."),
        (f"no uncoupled LC (53, {curves.convention})", curves.uncoupled_limit_cycles, "r:"),
    ]
    series += [(f"coupled: {k}", val, "-") for k, val in curves.coupled.items()]
    top = 0.0
    for label, y, style in series:
        y = np.where(np.isfinite(y), y, np.nan)
        ax.plot(y, curves.B, style, label=label)
        if np.any(np.isfinite(y)):
            top = max(top, float(np.nanmax(y)))
    ax.set_xlabel("virtual stiffness K [N/m]")
    ax.set_ylabel("virtual damping B [Ns/m]")
    filt = "no filter" if curves.f0 is None else f"f0 = {curves.f0:g} Hz, n = {curves.n}"
    ax.set_title(title or f"K-B boundaries ({filt}); regions lie toward K = 0")
    ax.set_xlim(0.0, 1.05 * top if top > 0 else 1.0)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7, loc="best")
    out = Path(out)
    fig.tight_layout()
    fig.savefig(out)
    plt.close(fig)
    return out


def plot_region_envelope(env: dict[str, np.ndarray], out: str | Path, title: str = "") -> Path:
    """Write the Fig. 7-style region envelopes as a PNG."""
    plt, fig, ax = _axes()
    top = 0.0
    for name, y in env.items():
        if name == "B":
            continue
        ax.plot(y, env["B"], "-o", ms=2.5, label=name)
        top = max(top, float(np.max(y)) if y.size else 0.0)
        i = int(np.argmax(y))
        ax.annotate(f"{name}: {y[i]:.0f} N/m", (y[i], env["B"][i]), fontsize=7)
    ax.set_xlabel("virtual stiffness K [N/m]")
    ax.set_ylabel("virtual damping B [Ns/m]")
    ax.set_title(title or "Largest K per region over the filter grid (regions lie toward K = 0)")
    ax.set_xlim(0.0, 1.15 * top if top > 0 else 1.0)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    out = Path(out)
    fig.tight_layout()
    fig.savefig(out)
    plt.close(fig)
    return out
