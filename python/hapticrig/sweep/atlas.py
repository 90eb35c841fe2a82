"""Design atlases: K_max of each region over the two axes that move it most.

For every region the atlas picks, among the swept axes, the two along which
log K_max spreads most (the mean, over the other axes, of the range of
log10 K_max along the axis), draws K_max over them with the remaining axes held
at the value with the most finite results (the middle one on a tie), and adds
contour lines at round stiffnesses (1, 2, 3, 5 x 10^k N/m).
"""

from __future__ import annotations

import json
import math
import os
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from .spec import Axis, SweepSpec

__all__ = ["atlas_axes", "plot_atlas", "report_section", "round_levels"]

_LABELS = {
    "m": "m [kg]",
    "b": "b [Ns/m]",
    "c": "c [N]",
    "delta": "Δ [m]",
    "T": "T [s]",
    "td": "t_d [s]",
    "bT_m": "b T / m",
    "td_T": "t_d / T",
    "cT2_mdelta": "c T² / (m Δ)",
}


def round_levels(lo: float, hi: float) -> list[float]:
    """Round stiffnesses 1, 2, 3, 5 x 10^k [N/m] strictly inside (lo, hi)."""
    if not (lo > 0 and hi > lo and math.isfinite(hi)):
        return []
    out = []
    for k in range(math.floor(math.log10(lo)), math.ceil(math.log10(hi)) + 1):
        for mant in (1, 2, 3, 5):
            v = mant * 10.0**k
            if lo < v < hi:
                out.append(v)
    return out


def _grid(spec: SweepSpec, table: Any, region: str) -> np.ndarray:
    """K_max of one region as an array over the spec's axes (NaN where missing)."""
    shape = tuple(len(a.values) for a in spec.axes)
    K = np.full(int(np.prod(shape)), np.nan)
    reg = np.asarray(table.column("region").to_pylist())
    sel = reg == region
    pts = np.asarray(table.column("point").to_numpy())[sel]
    k = np.asarray(table.column("K_max").to_numpy(zero_copy_only=False), dtype=float)[sel]
    K[pts] = k
    return K.reshape(shape)


def atlas_axes(spec: SweepSpec, K: np.ndarray) -> list[int]:
    """Indices (into ``spec.axes``) of up to two swept axes with the most spread of log K."""
    with np.errstate(divide="ignore", invalid="ignore"):
        logk = np.where((K > 0) & np.isfinite(K), np.log10(K), np.nan)
    spread = []
    for i, ax in enumerate(spec.axes):
        if len(ax.values) < 2:
            continue
        moved = np.moveaxis(logk, i, 0)
        ok = np.any(np.isfinite(moved), axis=0)
        if not np.any(ok):
            rng = 0.0
        else:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN columns: failed points
                hi, lo = np.nanmax(moved, axis=0), np.nanmin(moved, axis=0)
            rng = float(np.mean((hi - lo)[ok]))
        spread.append((rng, len(ax.values), i))
    spread.sort(key=lambda s: (-s[0], -s[1], s[2]))
    return sorted(i for _, _, i in spread[:2])


def _fixed_index(good: np.ndarray, axis: int) -> int:
    """Index at which a non-plotted axis is held: the one with the most finite K_max
    (failed or empty points draw nothing), nearest the middle on a tie."""
    n = good.shape[axis]
    counts = np.moveaxis(good, axis, 0).reshape(n, -1).sum(axis=1)
    mid = n // 2
    best = [i for i in range(n) if counts[i] == counts.max()]
    return min(best, key=lambda i: (abs(i - mid), i))


def _scale(ax: Any, which: str, axis: Axis) -> None:
    if axis.log:
        (ax.set_xscale if which == "x" else ax.set_yscale)("log")
        return
    from matplotlib.ticker import MaxNLocator

    (ax.xaxis if which == "x" else ax.yaxis).set_major_locator(MaxNLocator(6))
    ax.ticklabel_format(axis=which, style="sci", scilimits=(-2, 3))


def plot_atlas(
    spec: SweepSpec, table: Any, out_dir: str | os.PathLike[str], *, target: float | None = None
) -> list[Path]:
    """Draw one atlas PNG per region.

    Parameters
    ----------
    spec : SweepSpec
    table : pyarrow.Table
        ``results.parquet`` (columns point, region, K_max).
    out_dir : path-like
        Directory of the PNGs (created), ``K_max_<region>.png``.
    target : float, optional
        A stiffness [N/m] to draw as a thick contour (e.g. 3000).

    Returns
    -------
    list of Path
        The files written (none for a sweep without swept axes).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import LogNorm

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for region in spec.compute.regions:
        K = _grid(spec, table, region)
        idx = atlas_axes(spec, K)
        if not idx:
            continue
        sl: list[Any] = []
        fixed = []
        good_all = (K > 0) & np.isfinite(K)
        for i, a in enumerate(spec.axes):
            if i in idx:
                sl.append(slice(None))
            else:
                sl.append(_fixed_index(good_all, i))
                if len(a.values) > 1:
                    fixed.append(f"{a.name} = {a.values[sl[-1]]:.3g}")
        Z = K[tuple(sl)]
        fig, ax = plt.subplots(figsize=(6.4, 4.8), constrained_layout=True)
        good = Z[(Z > 0) & np.isfinite(Z)]
        if len(idx) == 1:
            a = spec.axes[idx[0]]
            ax.plot(a.values, Z, "o-")
            ax.set_xlabel(_LABELS[a.name])
            ax.set_ylabel("K_max [N/m]")
            _scale(ax, "x", a)
            if good.size:
                ax.set_yscale("log")
            for lev in round_levels(good.min(), good.max()) if good.size else []:
                ax.axhline(lev, color="0.7", lw=0.6)
        else:
            ay, ax_ = spec.axes[idx[0]], spec.axes[idx[1]]
            X, Y = np.meshgrid(ax_.values, ay.values)
            Zm = np.ma.masked_invalid(np.where(Z > 0, Z, np.nan))
            if good.size:
                mesh = ax.pcolormesh(
                    X,
                    Y,
                    Zm,
                    shading="nearest",
                    norm=LogNorm(vmin=good.min(), vmax=max(good.max(), good.min() * 1.0001)),
                    cmap="viridis",
                )
                fig.colorbar(mesh, ax=ax, label="K_max [N/m]")
                # contours of log10 K: straight on the log axes the atlas uses
                logz = np.ma.log10(Zm)
                levels = [v for v in round_levels(good.min(), good.max()) if v != target]
                if levels and min(Z.shape) > 1:
                    cs = ax.contour(
                        X, Y, logz, levels=np.log10(levels), colors="white", linewidths=0.8
                    )
                    ax.clabel(cs, fmt=lambda v: f"{10**v:.0f}", fontsize=8)
                if target is not None and good.min() < target < good.max() and min(Z.shape) > 1:
                    ct = ax.contour(
                        X, Y, logz, levels=[math.log10(target)], colors="red", linewidths=2.0
                    )
                    ax.clabel(ct, fmt=lambda v: f"{10**v:.0f} N/m", fontsize=9)
            ax.set_facecolor("0.85")
            if np.any(~((Z > 0) & np.isfinite(Z))):
                fixed.append("grey: K_max = 0 or failed")
            ax.set_xlabel(_LABELS[ax_.name])
            ax.set_ylabel(_LABELS[ay.name])
            _scale(ax, "x", ax_)
            _scale(ax, "y", ay)
        if not good.size:
            ax.text(0.5, 0.5, "no finite K_max in this slice", ha="center", transform=ax.transAxes)
        title = f"{region}: stiffest K_max"
        if fixed:
            title += "\n(" + ", ".join(fixed) + ")"
        ax.set_title(title, fontsize=10)
        path = out / f"K_max_{region}.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        written.append(path)
    return written


def report_section(sweep_dir: str | os.PathLike[str]):
    """A report :class:`~hapticrig.report.Section` with a sweep's atlas and summary.

    Parameters
    ----------
    sweep_dir : path-like
        A ``hapticrig sweep --out`` directory (``sweep.json``, ``atlas/*.png``).

    Raises
    ------
    FileNotFoundError
        If the directory has no ``sweep.json``.
    """
    from ..report import Figure, Section, Table

    d = Path(sweep_dir)
    meta_path = d / "sweep.json"
    if not meta_path.is_file():
        raise FileNotFoundError(
            f"'{d}' is not a sweep directory (no sweep.json); run hapticrig sweep SPEC --out {d}"
        )
    meta = json.loads(meta_path.read_text())
    dd = meta["dedup"]
    sec = Section(
        "Design sweep atlas",
        paragraphs=[
            f"{meta['points']} design points, {dd['searches_needed']} distinct normalized "
            f"designs searched ({100 * dd['saved_fraction']:.1f} % of the searches saved by "
            f"the scaling), {meta['n_failures']} failed rows, {meta['workers']} Dask workers "
            f"({meta['scheduler']}), {meta['timings']['wall_s']:.1f} s wall."
        ],
        tables=[
            Table(
                ["axis", "values"],
                [[k, json.dumps(v)] for k, v in meta["spec"].get("device", {}).items()]
                + [[k, json.dumps(v)] for k, v in meta["spec"].get("normalized", {}).items()],
                caption="Swept axes",
            )
        ],
    )
    for png in sorted((d / "atlas").glob("*.png")):
        sec.figures.append(Figure(png, f"{png.stem.replace('K_max_', '')}: K_max over the sweep"))
    return sec
