"""Normalized groups of the boundary and the deduplication they allow.

With time measured in samples (s T), mass in units of m and length in units
of the quantization interval Delta, the loop of Fig. 2(a) with the
spring-damper law (15) and its low-pass filter depends only on

* b T / m (plant damping), t_d / T (delay in samples),
* c T^2 / (m Delta) (Coulomb friction against one count of quantization),
* K T^2 / m, B T / m and f0 T (the gains and the filter),

so two devices related by a change of units of mass (mu), time (sigma) and
length (lambda), m' = mu m, T' = sigma T, Delta' = lambda Delta, b' = mu b / sigma,
c' = mu lambda c / sigma^2, t_d' = sigma t_d, have the same regions in the
normalized (K T^2/m, B T/m, f0 T) space. The stiffest gains of one are those of
the other rescaled, K' = mu K / sigma^2, B' = mu B / sigma, f0' = f0 / sigma,
provided the *search* is the same normalized problem: the B and f0 ranges (or
grid) and the search tolerances scaled the same way. The key of a design point
therefore holds the three device groups and the normalized search problem; with
``ranges = "physical"`` (the same B and f0 ranges at every point, as
``hapticrig limits``) only points with equal m and T share a key, with
``ranges = "scaled"`` any two points with equal groups do.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..analysis import PAPER_GRID, SearchGrid, SearchOptions
from .spec import REFERENCE_M_KG, REFERENCE_T_S, ComputeSettings

__all__ = ["DesignGroups", "SearchProblem", "design_groups", "group_points", "search_problem"]

#: Significant digits to which the normalized key is rounded (float noise of the
#: conversions is ~1e-16 relative; distinct designs differ far more).
KEY_DIGITS = 10


class DesignGroups(NamedTuple):
    """The device's normalized groups (all dimensionless)."""

    bT_m: float
    td_T: float
    cT2_mdelta: float


def design_groups(m: float, b: float, c: float, delta: float, T: float, td: float) -> DesignGroups:
    """Normalized groups of one device.

    Parameters
    ----------
    m : float
        Mass [kg].
    b : float
        Viscous damping [Ns/m].
    c : float
        Coulomb friction [N].
    delta : float
        Quantization interval [m].
    T : float
        Sample period [s].
    td : float
        Delay [s].
    """
    return DesignGroups(b * T / m, td / T, c * T * T / (m * delta))


class SearchProblem(NamedTuple):
    """The stiffest-gains search of one point, in physical units.

    Attributes
    ----------
    grid : SearchGrid or None
        The grid of ``search = "paper"`` (None: continuous).
    B_range : tuple of float
        Continuous search range of B [Ns/m].
    f0_range : tuple of float
        Continuous search range of f0 [Hz].
    options : SearchOptions
        Search tolerances (B_xatol [Ns/m], f0_xatol [Hz] scaled with the point when
        ``ranges = "scaled"``).
    """

    grid: SearchGrid | None
    B_range: tuple[float, float]
    f0_range: tuple[float, float]
    options: SearchOptions


def _scales(compute: ComputeSettings, m: float, T: float) -> tuple[float, float]:
    """(B scale, f0 scale) from the reference device to a point."""
    if compute.ranges == "scaled":
        return (m / T) / (REFERENCE_M_KG / REFERENCE_T_S), REFERENCE_T_S / T
    return 1.0, 1.0


def search_problem(compute: ComputeSettings, m: float, T: float) -> SearchProblem:
    """The search that ``stiffest`` runs at a point of mass m [kg] and period T [s]."""
    sb, sf = _scales(compute, m, T)
    base = SearchOptions()
    options = base._replace(B_xatol=base.B_xatol * sb, f0_xatol=base.f0_xatol * sf)
    grid = None
    if compute.search == "paper":
        grid = SearchGrid(PAPER_GRID.B * sb, PAPER_GRID.f0 * sf)
    B_range = (compute.B_range[0] * sb, compute.B_range[1] * sb)
    f0_range = (compute.f0_range[0] * sf, compute.f0_range[1] * sf)
    return SearchProblem(grid, B_range, f0_range, options)


def _round(x: np.ndarray) -> np.ndarray:
    """Round to KEY_DIGITS significant digits (exact zeros stay zero)."""
    x = np.asarray(x, dtype=float)
    with np.errstate(divide="ignore"):
        mag = np.where(x == 0, 0.0, np.floor(np.log10(np.abs(np.where(x == 0, 1.0, x)))))
    scale = 10.0 ** (KEY_DIGITS - 1 - mag)
    return np.round(x * scale) / scale


def group_points(points: dict[str, np.ndarray], compute: ComputeSettings) -> np.ndarray:
    """Normalized design id of every point (equal ids: the same normalized problem).

    Parameters
    ----------
    points : dict of numpy.ndarray
        Columns m, b, c, delta, T, td (see :meth:`SweepSpec.points`).
    compute : ComputeSettings

    Returns
    -------
    numpy.ndarray of int
        ``design[i]`` for point i; ids are numbered in order of first appearance.
    """
    m, T = points["m"], points["T"]
    cols = [
        points["b"] * T / m,
        points["td"] / T,
        points["c"] * T * T / (m * points["delta"]),
    ]
    # the normalized search problem: B ranges and tolerances scale with T/m, f0 with T
    if compute.ranges == "scaled":
        sb = np.ones_like(m)
        sf = np.ones_like(m)
    else:
        sb = T / m
        sf = T
    cols += [sb, sf]
    key = np.stack([_round(c) for c in cols], axis=1)
    _, first, inverse = np.unique(key, axis=0, return_index=True, return_inverse=True)
    inverse = inverse.reshape(-1)
    # renumber by first appearance so ids follow the point order
    order = np.argsort(first, kind="stable")
    rank = np.empty_like(order)
    rank[order] = np.arange(order.size)
    return rank[inverse]
