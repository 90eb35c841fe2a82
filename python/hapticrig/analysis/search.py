"""Stiffest rendering per intersection region (Section III-E, Table I).

For a device, find the control parameters (B, f0, n) that allow the largest
virtual stiffness K in a region such as A1, B1 or B2.

Structure used instead of brute-force gridding in K:

* for fixed (B, f0, n) every region is a finite union of K-intervals
  (:mod:`hapticrig.analysis.regions`), so its largest K is exact;
* the uncoupled boundary K_max comes from the crossing polynomial of the
  characteristic polynomial P1 + B P2 + K R, which is affine in both B and K;
  on a grid, all B values of one (f0, n) share P1, P2, R and every node's
  crossings and root checks are solved together as batched companion-matrix
  eigenvalue problems;
* cheap upper bounds (the quantization limits are closed forms; passivity is
  bounded from its frequency grid) prune the nodes: a node is evaluated exactly
  only if its bound beats the best value found so far;
* the continuous search refines the best grid node of each filter order by
  nested bounded Brent searches over B and f0, seeded with the grid optimum, so
  it never returns less than the grid, and every returned K is re-classified.
"""

from __future__ import annotations

import functools
import math
import time
from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np

from . import _validate as v
from .batch import _damper_parts
from .errors import BoundaryPrecisionError
from .passivity import DEFAULT_N_THETA, _theta_grid, passivity_k_interval
from .plant import plant_elements
from .quantization import baf_attenuation, baf_factor
from .regions import _intersect, _iv, _subtract, classify, parse_region, region_sets, sup
from .stability import DEFAULT_TOLERANCES, StabilityTolerances, _k_max_of, _loop

__all__ = [
    "PAPER_GRID",
    "RegionOptimum",
    "SearchGrid",
    "SearchOptions",
    "StiffestResult",
    "batched_uncoupled_k_max",
    "stiffest",
]


class SearchGrid(NamedTuple):
    """Grid of control parameters: B [Ns/m] and f0 [Hz] values."""

    B: np.ndarray
    f0: np.ndarray


PAPER_GRID = SearchGrid(np.linspace(0.0, 20.0, 20), np.arange(10.0, 501.0, 10.0))


class SearchOptions(NamedTuple):
    """Speed/accuracy settings of :func:`stiffest` (defaults in brackets).

    Attributes
    ----------
    B_xatol : float
        Absolute tolerance of the continuous search in B [Ns/m] (1e-3).
    f0_xatol : float
        Absolute tolerance of the continuous search in f0 [Hz] (1e-2).
    refine_within : float
        Orders whose grid optimum is within this fraction of the best are
        refined continuously (0.05).
    search_n_theta : int
        Passivity frequency grid used while searching (512); the returned
        optimum is re-checked with ``n_theta``.
    certify_rel : float
        Relative gap at which the certified continuous search stops (1e-2).
    certify_max_boxes : int
        Boxes the certified search may evaluate per region (5000); the gap
        proven when the cap is hit is returned.
    safety_rel : float
        Returned K_max = supremum (1 - safety_rel), inside the open region (1e-9).
    n_theta : int
        Frequency grid of the passivity supremum (2048).
    stability : StabilityTolerances
        Tolerances of the exact stability boundary.
    """

    B_xatol: float = 1e-3
    f0_xatol: float = 1e-2
    refine_within: float = 0.05
    safety_rel: float = 1e-9
    n_theta: int = DEFAULT_N_THETA
    search_n_theta: int = 512
    stability: StabilityTolerances = DEFAULT_TOLERANCES
    certify_rel: float = 1e-2
    certify_max_boxes: int = 5000


DEFAULT_OPTIONS = SearchOptions()
#: Grid nodes whose uncoupled K_max is computed together when the lazy search needs one.
_KST_BATCH = 64


class RegionOptimum(NamedTuple):
    """Stiffest rendering found in one region.

    Attributes
    ----------
    region : str
        e.g. "B2" or "B2-eq52".
    K_max : float
        Largest K [N/m] (inside the region by ``safety_rel``); 0 if the region is
        empty on the searched set, inf if unbounded.
    B : float
        Virtual damping [Ns/m].
    f0 : float or None
        Cut-off [Hz] (None when irrelevant: B = 0 or n = 0).
    w0 : float or None
        2 pi f0 [rad/s].
    n : int or None
        Filter order (None when irrelevant).
    binding : str
        Which condition bounds K at the optimum.
    bounds : dict
        The K limits of each condition at the optimum [N/m].
    certified_gap : float or None
        Relative gap proven by the continuous search: no (B, f0, n) in the box
        gives more than K_max (1 + certified_gap). 0 for grid answers; None where
        no certificate is computed (C regions).
    """

    region: str
    K_max: float
    B: float
    f0: float | None
    w0: float | None
    n: int | None
    binding: str
    bounds: dict[str, float]
    certified_gap: float | None = 0.0

    def to_dict(self) -> dict[str, Any]:
        def clean(x):
            if isinstance(x, float | np.floating):
                x = float(x)
                return x if math.isfinite(x) else None
            return x

        d = {k: clean(val) for k, val in self._asdict().items() if k != "bounds"}
        d["bounds"] = {k: clean(val) for k, val in self.bounds.items()}
        return d


class StiffestResult(NamedTuple):
    """Result of :func:`stiffest`: per-region optima and the search's own wall time [s]."""

    regions: dict[str, RegionOptimum]
    elapsed_s: float
    mode: str
    n_exact_evaluations: int

    def to_dict(self) -> dict[str, Any]:
        return {
            "regions": {k: r.to_dict() for k, r in self.regions.items()},
            "elapsed_s": self.elapsed_s,
            "mode": self.mode,
            "n_exact_evaluations": self.n_exact_evaluations,
        }


# -- batched uncoupled boundary ----------------------------------------------------------
def _bpolymul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    out = np.zeros((a.shape[0], a.shape[1] + b.shape[1] - 1), dtype=np.result_type(a, b))
    for i in range(a.shape[1]):
        out[:, i : i + b.shape[1]] += a[:, i : i + 1] * b
    return out


def _broots(c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Roots of each row polynomial (ascending coefficients); (roots, ok-mask)."""
    lead = c[:, -1]
    ok = (lead != 0.0) & np.all(np.isfinite(c), axis=1)
    d = c.shape[1] - 1
    M = c.shape[0]
    comp = np.zeros((M, d, d))
    safe = np.where(ok, lead, 1.0)
    comp[:, 0, :] = -(c[:, d - 1 :: -1] / safe[:, None])
    if d > 1:
        idx = np.arange(d - 1)
        comp[:, idx + 1, idx] = 1.0
    return np.linalg.eigvals(comp), ok


def _bpolyval(c: np.ndarray, x: np.ndarray) -> np.ndarray:
    acc = np.zeros(x.shape, dtype=complex)
    for j in range(c.shape[1] - 1, -1, -1):
        acc = acc * x + c[:, j : j + 1]
    return acc


def _bstable(P: np.ndarray, R: np.ndarray, K: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    roots, ok = _broots(P + K[:, None] * R)
    return ok & (np.max(roots.real, axis=1) < 0.0), ok


def batched_uncoupled_k_max(
    P: np.ndarray, R: np.ndarray, tol: StabilityTolerances = DEFAULT_TOLERANCES
) -> tuple[np.ndarray, np.ndarray]:
    """Uncoupled K_max for many characteristic polynomials at once.

    Parameters
    ----------
    P, R : numpy.ndarray, shape (M, N+1)
        Rows of P~(s) and R~(s) (ascending), as built by the stability module.

    Returns
    -------
    k_max : numpy.ndarray, shape (M,)
        K_max [N/m] per row (nan where ``ok`` is False).
    ok : numpy.ndarray of bool
        False where the batch could not decide (degenerate degree, or a stable
        island right after the first crossing); those rows need the scalar path.
    """
    M, n1 = P.shape
    sgn_e = (-1.0) ** np.arange((n1 + 1) // 2)
    sgn_o = (-1.0) ** np.arange(n1 // 2)
    Pe, Po = P[:, 0::2] * sgn_e, P[:, 1::2] * sgn_o
    Re, Ro = R[:, 0::2] * sgn_e, R[:, 1::2] * sgn_o
    a, b = _bpolymul(Po, Re), _bpolymul(Pe, Ro)
    w = max(a.shape[1], b.shape[1])
    S = np.zeros((M, w))
    S[:, : a.shape[1]] += a
    S[:, : b.shape[1]] -= b
    lam, ok = _broots(S)
    real = (lam.real > 0) & (np.abs(lam.imag) <= tol.real_root_rel * np.abs(lam))
    x = 1j * np.sqrt(np.where(real, lam.real, 1.0))
    ratio = _bpolyval(P, x) / _bpolyval(R, x)
    Kc = -ratio.real
    good = real & (np.abs(ratio.imag) <= 1e-6 * np.abs(ratio)) & (Kc > 0)
    Kc = np.where(good, Kc, np.inf)
    with np.errstate(divide="ignore", invalid="ignore"):
        kpi = np.where(R[:, -1] != 0, -P[:, -1] / R[:, -1], np.inf)
        k0 = np.where(R[:, 0] != 0, -P[:, 0] / R[:, 0], np.inf)
    ends = np.stack([kpi, k0], axis=1)
    ends = np.where(ends > 0, ends, np.inf)
    allk = np.sort(np.concatenate([Kc, ends], axis=1), axis=1)
    k1, k2 = allk[:, 0], allk[:, 1]
    mid1 = np.where(np.isfinite(k1), 0.5 * k1, 1.0)
    mid2 = np.where(np.isfinite(k2), 0.5 * (k1 + k2), 2.0 * k1)
    s1, ok1 = _bstable(P, R, mid1)
    s2, ok2 = _bstable(P, R, np.where(np.isfinite(mid2), mid2, 1.0))
    k_max = np.where(s1, k1, 0.0)
    ok = ok & ok1 & (ok2 | ~s1 | ~np.isfinite(k1))
    ok &= ~(s1 & s2 & np.isfinite(k1))
    return np.where(ok, k_max, np.nan), ok


def _grid_k_stab(model, grid: SearchGrid, n: int, tol: StabilityTolerances) -> np.ndarray:
    """K_max on the (B, f0) grid for filter order n; shape (len(B), len(f0)).

    All nodes at once (:func:`hapticrig.analysis.batch.uncoupled_k_max_many`);
    ``tol`` is accepted for the callers' signature, the batch uses the defaults.
    """
    from .batch import uncoupled_k_max_many

    Bs = np.asarray(grid.B, dtype=float)
    fs = np.asarray(grid.f0, dtype=float)
    BB, FF = np.meshgrid(Bs, fs, indexing="ij")
    return uncoupled_k_max_many(model, BB, FF, n, verify=False, polish_steps=0)[0]


def _damper_pi(th: np.ndarray, f0: np.ndarray, n: int, k: int, T: float) -> np.ndarray:
    """Pi_B(theta) per unit B: -Re{e^{-j(k+1) theta} H(e^{j theta})^n}, shape (f0, theta)."""
    x = 2.0 * math.pi * np.asarray(f0, dtype=float)[:, None] * T
    a, oma = np.exp(-x), -np.expm1(-x)
    hn = (oma / (1.0 - a * np.exp(-1j * th)[None, :])) ** n
    return -np.real(np.exp(-1j * (k + 1) * th)[None, :] * hn)


def _spring_pi(th: np.ndarray, k: int, T: float) -> np.ndarray:
    """Pi_K(theta) per unit K: (T/2) sin((k + 1/2) theta)/sin(theta/2) (2k + 1 at 0)."""
    s = np.sin(0.5 * th)
    with np.errstate(divide="ignore", invalid="ignore"):
        d = np.where(th == 0.0, 2.0 * k + 1.0, np.sin((k + 0.5) * th) / np.where(s == 0, 1, s))
    return 0.5 * T * d


@functools.lru_cache(maxsize=32)
def _spring_table(n_theta: int, k: int, T: float) -> tuple[np.ndarray, np.ndarray]:
    """(theta, Pi_K(theta)) on the passivity grid where Pi_K > 0 (read-only, cached:
    the pruning bounds take them once per grid size, delay and period)."""
    th = _theta_grid(n_theta)
    pk = _spring_pi(th, k, T)
    pos = pk > 1e-14 * T
    th, pk = th[pos], pk[pos]
    th.flags.writeable = False
    pk.flags.writeable = False
    return th, pk


def _grid_passive_hi(model, grid: SearchGrid, n: int, n_theta: int) -> np.ndarray:
    """Upper bounds of the passive K range on the grid (grid minimum over theta)."""
    _m, b, _c, _d, T, k = v.model_params(model)
    th, pk = _spring_table(n_theta, k, T)
    pb = _damper_pi(th, np.asarray(grid.f0, dtype=float), n, k, T)  # (f0, theta)
    Bs = np.asarray(grid.B, dtype=float)
    bounds = (b - Bs[:, None, None] * pb[None, :, :]) / pk[None, None, :]
    return np.min(bounds, axis=2)


def _grid_quant_hi(model, grid: SearchGrid, n: int, convention: str) -> dict[int, np.ndarray]:
    """Upper ends of the (44), (52), (53) K-intervals on the grid (closed forms, B >= 0 aware)."""
    _m, b, c, delta, T, k = v.model_params(model)
    Bs = np.asarray(grid.B, dtype=float)[:, None]
    if delta == 0.0:
        full = np.full((Bs.size, len(grid.f0)), np.inf)
        return {1: full, 2: full, 3: full}
    g0, s1, dbaf = (x[None, :] for x in _damper_parts(np.asarray(grid.f0), n, T))
    frac, use_abs = baf_factor(convention)
    # an amplifier lag multiplies |Q|_BAF in (52)/(53) by tanh(pi amp_bw_hz T), which
    # divides their budgets (regions._quant_intervals)
    att = baf_attenuation(model)
    q1 = c / delta - np.abs(Bs) * s1 - Bs * g0
    d = Bs * dbaf
    if use_abs or k % 2 == 0:
        q2 = c / (frac * delta * att) - d
        q3 = (c + b * delta / T) / (frac * delta * att) - d
    else:
        q2 = np.full(q1.shape, np.inf)
        q3 = np.full(q1.shape, np.inf)
    return {q: np.where(x > 0, x, 0.0) for q, x in ((1, q1), (2, q2), (3, q3))}


# -- exact evaluation at one node ---------------------------------------------------------
def _node_value(
    model,
    region,
    B,
    f0,
    n,
    k_stab,
    opts: SearchOptions,
    n_theta: int | None = None,
    passive_cache: dict | None = None,
) -> tuple[float, Any]:
    """Exact supremum of the region's K-set at one node (passivity only when it matters).

    ``passive_cache`` keeps the passive K-intervals of one search: at B = 0 the law is
    the spring alone, so the interval is the same at every (f0, n) and is computed once.
    """
    stab, quant, conv = parse_region(region)
    sets = region_sets(model, B, f0, n, convention=conv, k_stab=k_stab, need_passive=False)
    if stab == "B":
        cand = sup(_intersect(sets.stable, _quant_set(sets, quant)))
        # Passive implies uncoupled stable, and a coarse frequency grid bounds the
        # passive range from above: when it stays below cand, passivity cannot cut it.
        if cand <= 0.0 or cand > _passive_hi_bound(model, B, f0, n):
            return cand, sets
    if stab in "AB":
        nt = opts.search_n_theta if n_theta is None else n_theta
        key = (0.0, None, 0, nt) if B == 0.0 else (float(B), f0, n, nt)
        if passive_cache is not None and key in passive_cache:
            lo, hi = passive_cache[key]
        else:
            lo, hi = passivity_k_interval(model, B, f0, n, nt)
            if passive_cache is not None:
                passive_cache[key] = (lo, hi)
        # as region_sets(need_passive=True) builds it
        sets = sets._replace(passive=_iv(lo, hi) if math.isfinite(hi) else [])
    return sup(sets.region(stab, quant)), sets


def _passive_hi_bound(model, B, f0, n, n_theta: int = 256) -> float:
    """An upper bound of the passive K range: the minimum over a coarse theta grid."""
    _m, b, _c, _d, T, k = v.model_params(model)
    th, pk = _spring_table(n_theta, k, T)
    if B == 0.0 or n == 0 or f0 is None:
        pb = np.full(th.size, -1.0)
    else:
        pb = _damper_pi(th, np.array([f0]), n, k, T)[0]
    return float(np.min((b - B * pb) / pk))


def _quant_set(sets, quant: int):
    everything = [(0.0, math.inf)]
    return {
        1: sets.q1,
        2: _subtract(sets.q_malicious_free, sets.q1),
        3: _subtract(sets.q_uncoupled_free, sets.q_malicious_free),
        4: _subtract(everything, sets.q_uncoupled_free),
    }[quant]


def _binding(sets, region: str, K: float) -> tuple[str, dict[str, float]]:
    bounds = {
        "uncoupled_stability": sup(sets.stable),
        "sampled_data_passivity": sup(sets.passive) if sets.passive else 0.0,
        "quantization_passivity_eq44": sup(sets.q1),
        "malicious_touch_eq52": sup(sets.q_malicious_free),
        "uncoupled_limit_cycles_eq53": sup(sets.q_uncoupled_free),
    }
    best = min(
        bounds, key=lambda key: abs(bounds[key] - K) if math.isfinite(bounds[key]) else 1e300
    )
    return best, bounds


def stiffest(
    model,
    regions: Sequence[str] = ("A1", "B1", "B2"),
    orders: Sequence[int] = (1, 2, 3, 4),
    grid: SearchGrid | str | None = None,
    *,
    B_range: tuple[float, float] = (0.0, 20.0),
    f0_range: tuple[float, float] | None = None,
    options: SearchOptions = DEFAULT_OPTIONS,
) -> StiffestResult:
    """The largest virtual stiffness in each region, and the B, f0, n that give it.

    Parameters
    ----------
    model : hapticrig.DeviceModel
    regions : sequence of str
        Region names "A1" ... "C4"; "B2" uses Table I's reading of (52)
        (c > |Q(-1)| Delta), "B2-eq52" the derivation's c > |Q(-1)| Delta/2.
    orders : sequence of int
        Filter orders n to search (>= 1).
    grid : SearchGrid, "paper" or None
        "paper": B = linspace(0, 20, 20) Ns/m, f0 = 10, 20, ..., 500 Hz, as Table I.
        None (default): the global continuous search over B in ``B_range`` [Ns/m],
        f0 in ``f0_range`` [Hz] and the orders, certified by branch and bound
        (:mod:`hapticrig.analysis.certified`; ``certified_gap`` in each result) and
        seeded by the paper-resolution grid over the box, so it never returns less.
    B_range : (float, float)
        Default (0, 20) Ns/m, the paper's damping range.
    f0_range : (float, float), optional
        Default (1 Hz, Nyquist 1/(2T)): below 1 Hz a velocity filter no longer
        passes haptic motion, and above Nyquist a first-order filter stops being a
        low-pass on the sampled signal.
    options : SearchOptions

    Returns
    -------
    StiffestResult
    """
    t0 = time.perf_counter()
    orders = [v.filter_order(n) for n in orders]
    if not orders or min(orders) < 1:
        raise ValueError(f"orders must be filter orders >= 1, got {list(orders)}")
    for r in regions:
        parse_region(r)
    continuous = grid is None
    if isinstance(grid, str):
        if grid != "paper":
            raise ValueError(f"unknown grid {grid!r}; use 'paper' or a SearchGrid")
        grid = PAPER_GRID
    elif grid is None:
        T = v.positive(model.T, "sample period T", "s")
        if f0_range is None:
            f0_range = (1.0, 0.5 / T)
        lo_b, hi_b = (v.finite(x, "B_range", "Ns/m") for x in B_range)
        lo_f, hi_f = (v.positive(x, "f0_range", "Hz") for x in f0_range)
        if not (hi_b > lo_b and hi_f > lo_f):
            raise ValueError(f"empty search box B_range={B_range}, f0_range={f0_range}")
        if lo_b < 0:
            raise ValueError(
                f"B_range must start at B >= 0 for the certified search, got {lo_b} Ns/m "
                "(negative damping is never passive and its bounds are not derived)"
            )
        if hi_f > 0.5 / T * (1 + 1e-12):
            raise ValueError(
                f"f0_range reaches {hi_f:g} Hz, above the Nyquist frequency {0.5 / T:g} Hz "
                f"of T = {T:g} s; use an upper cut-off of at most 1/(2T)"
            )
        # the seed grid: paper resolution over the box, plus the paper's own nodes
        # inside it, so the continuous answer is never below the paper-grid one
        pb = PAPER_GRID.B[(PAPER_GRID.B >= lo_b) & (PAPER_GRID.B <= hi_b)]
        pf = PAPER_GRID.f0[(PAPER_GRID.f0 >= lo_f) & (PAPER_GRID.f0 <= hi_f)]
        grid = SearchGrid(
            np.union1d(np.linspace(lo_b, hi_b, 20), pb), np.union1d(np.linspace(lo_f, hi_f, 50), pf)
        )
    Bs = np.asarray(grid.B, dtype=float)
    fs = np.asarray(grid.f0, dtype=float)
    if Bs.size == 0 or fs.size == 0 or np.any(fs <= 0) or not np.all(np.isfinite(Bs)):
        raise ValueError("the grid needs finite B values and positive f0 values [Hz]")

    shape = (Bs.size, fs.size)
    BB, FF = np.meshgrid(Bs, fs, indexing="ij")
    # K_max of uncoupled stability is computed lazily, in batches, only at the nodes
    # whose cheaper bounds (closed-form quantization limits, passivity's frequency
    # grid) could still beat the best value found: typically 10-20 % of the grid.
    kst = {n: np.full(shape, np.nan) for n in orders}

    def fill_kst(n: int, flat: np.ndarray) -> None:
        from .batch import uncoupled_k_max_many

        todo = flat[np.isnan(kst[n].flat[flat])]
        if todo.size:
            B_t, f_t = BB.flat[todo], FF.flat[todo]
            kst[n].flat[todo] = uncoupled_k_max_many(
                model, B_t, f_t, n, verify=False, polish_steps=0
            )[0]

    need_a = any(parse_region(r)[0] == "A" for r in regions)
    rigid = plant_elements(model).rigid
    # a pruning bound only (any set of theta bounds the passive K from above, and
    # every node that survives it is evaluated exactly): 128 frequencies suffice
    kpas = {n: _grid_passive_hi(model, grid, n, 128) for n in orders} if need_a else {}
    convs = {parse_region(r)[2] for r in regions}
    kq = {(n, c): _grid_quant_hi(model, grid, n, c) for n in orders for c in convs}

    n_exact = 0
    out: dict[str, RegionOptimum] = {}
    found: list[tuple[str, RegionOptimum, float, int]] = []
    pcache: dict = {}
    for region in regions:
        stab, quant, conv = parse_region(region)
        per_n: dict[int, tuple[float, int, int]] = {}
        best = (-math.inf, None)
        for n in orders:
            cheap = kpas[n] if stab == "A" else np.full(shape, np.inf)
            if quant < 4:
                cheap = np.minimum(cheap, kq[(n, conv)][quant])
            ub = cheap.copy()
            # A lies inside the stable set; for the rigid plant passivity implies
            # stability, so K_max only prunes the B regions, but with plant elements
            # (an amplifier lag is outside (13)) it can bind A first
            use_kst = stab == "B" or not rigid
            if use_kst:
                known = ~np.isnan(kst[n])
                ub[known] = np.minimum(ub[known], kst[n][known])
            done = np.zeros(shape, dtype=bool)
            nbest = -math.inf
            while True:
                flat = int(np.argmax(np.where(done, -np.inf, ub)))
                top = ub.flat[flat]
                if done.flat[flat] or top <= 0:
                    break
                if nbest > -math.inf and top <= max(nbest, best[0] * (1 - options.refine_within)):
                    break
                if np.isnan(kst[n].flat[flat]):
                    # the next batch: the best cheap bounds still lacking K_max
                    pending = np.flatnonzero(np.isnan(kst[n]) & ~done)
                    pick = pending[np.argsort(-ub.flat[pending], kind="stable")[:_KST_BATCH]]
                    fill_kst(n, np.union1d(pick, [flat]))
                    if use_kst:
                        ub = np.where(np.isnan(kst[n]), ub, np.minimum(cheap, kst[n]))
                    continue
                i, j = np.unravel_index(flat, shape)
                done[i, j] = True
                val, _ = _node_value(
                    model, region, Bs[i], fs[j], n, kst[n][i, j], options, passive_cache=pcache
                )
                n_exact += 1
                if val > nbest:
                    nbest = val
                    per_n[n] = (val, int(i), int(j))
            if n in per_n and per_n[n][0] > best[0]:
                best = (per_n[n][0], n)
        if best[1] is None or not best[0] > 0.0:
            # no node has a K > 0 in this region
            out[region] = RegionOptimum(region, 0.0, math.nan, None, None, None, "empty", {})
            continue
        cand: list[tuple[float, float, float, int]] = []
        for n, (val, i, j) in per_n.items():
            cand.append((val, Bs[i], fs[j], n))
        val, B_opt, f_opt, n_opt = max(cand, key=lambda c: c[0])
        gap_ub = None
        if continuous and stab in "AB":
            from .certified import certified_optimum

            cert = certified_optimum(
                model,
                region,
                orders,
                (lo_b, hi_b),
                (lo_f, hi_f),
                rel_tol=options.certify_rel,
                max_boxes=options.certify_max_boxes,
                seed=(val, B_opt, f_opt, n_opt),
            )
            n_exact += cert.n_boxes
            if cert.K > val:
                val, B_opt, f_opt, n_opt = cert.K, cert.B, cert.f0, cert.n
            gap_ub = cert.upper_bound
        elif continuous:
            refined = []
            for cv, B0, f00, n in cand:
                if cv < best[0] * (1 - options.refine_within):
                    continue
                rv, rb, rf, cnt = _refine(model, region, n, B0, f00, Bs, fs, options)
                n_exact += cnt
                refined.append((rv, rb, rf, n) if rv > cv else (cv, B0, f00, n))
            val, B_opt, f_opt, n_opt = max(refined or cand, key=lambda c: c[0])
        res = _finish(model, region, val, B_opt, f_opt, n_opt, options)
        found.append((region, res, float(f_opt), int(n_opt)))
        if continuous:
            gap = None
            if gap_ub is not None and res.K_max > 0 and math.isfinite(res.K_max):
                gap = max(gap_ub / res.K_max - 1.0, 0.0)
            res = res._replace(certified_gap=gap)
        out[region] = res
    # every returned point re-classified, all regions together
    _recheck(model, found, options)
    return StiffestResult(
        out, time.perf_counter() - t0, "continuous" if continuous else "grid", n_exact
    )


def _refine(model, region, n, B0, f00, Bs, fs, opts: SearchOptions):
    from scipy import optimize

    dB = float(np.max(np.diff(Bs))) if Bs.size > 1 else 1.0
    df = float(np.max(np.diff(fs))) if fs.size > 1 else 1.0
    b_lo, b_hi = max(Bs.min(), B0 - dB), min(Bs.max(), B0 + dB)
    f_lo, f_hi = max(fs.min(), f00 - df), min(fs.max(), f00 + df)
    count = [0]
    tol = opts.stability._replace(polish_steps=0)

    def value(B: float, f0: float) -> float:
        count[0] += 1
        ks = _k_max_of(_loop(model, B, f0, n), tol, verify=False)[0]
        return _node_value(model, region, B, f0, n, ks, opts)[0]

    def inner(f0: float) -> tuple[float, float]:
        if b_hi - b_lo <= opts.B_xatol:
            return value(b_lo, f0), b_lo
        r = optimize.minimize_scalar(
            lambda B: -value(B, f0),
            bounds=(b_lo, b_hi),
            method="bounded",
            options={"xatol": opts.B_xatol},
        )
        best = (-r.fun, float(r.x))
        for edge in {b_lo, b_hi} & {float(Bs.min()), float(Bs.max())}:
            ev = value(edge, f0)
            if ev > best[0]:
                best = (ev, edge)
        return best

    seen: dict[float, tuple[float, float]] = {}

    def outer(f0: float) -> float:
        seen[f0] = inner(f0)
        return -seen[f0][0]

    optimize.minimize_scalar(
        outer, bounds=(f_lo, f_hi), method="bounded", options={"xatol": opts.f0_xatol}
    )
    f_best = max(seen, key=lambda f: seen[f][0])
    return seen[f_best][0], seen[f_best][1], f_best, count[0]


def _recheck(model, found: Sequence[tuple[str, RegionOptimum, float, int]], opts) -> None:
    """Re-classify every returned optimum; BoundaryPrecisionError where one falls outside.

    ``found`` holds (region, optimum, f0 [Hz], n) with the f0 and n of the search
    (kept when B = 0 makes them irrelevant). At the default passivity grid all points
    are classified in one call of the array classifier
    (:func:`hapticrig.analysis.batch.classify_many`, tested to give the
    per-configuration answers; its rows that need more than double precision go to
    the per-configuration path inside it), one call per (52)/(53) convention; at
    another ``n_theta`` each point goes to the per-configuration path with that grid.
    """
    todo = [x for x in found if math.isfinite(x[1].K_max)]
    by_conv: dict[str, list[tuple[str, RegionOptimum, float, int]]] = {}
    for x in todo:
        by_conv.setdefault(parse_region(x[0])[2], []).append(x)
    for conv, rows in by_conv.items():
        if opts.n_theta == DEFAULT_N_THETA:
            from .batch import classify_many

            got = classify_many(
                model,
                np.array([o.K_max for _r, o, _f, _n in rows]),
                np.array([o.B for _r, o, _f, _n in rows]),
                np.array([f for _r, _o, f, _n in rows], dtype=float),
                np.array([nn for _r, _o, _f, nn in rows]),
                baf_convention=conv,
                labels=[r for r, _o, _f, _n in rows],
            )
            regions = [
                (str(s), int(q))
                for s, q in zip(got.stability_region, got.quantization_region, strict=True)
            ]
        else:
            regions = []
            for _r, o, f, nn in rows:
                c = classify(model, o.K_max, o.B, f, nn, baf_convention=conv, n_theta=opts.n_theta)
                regions.append((c.stability_region, c.quantization_region))
        for (region, o, f, nn), (s_got, q_got) in zip(rows, regions, strict=True):
            stab, quant, _conv = parse_region(region)
            if s_got != stab or q_got != quant:
                raise BoundaryPrecisionError(
                    f"region {region}: K = {o.K_max:.10g} N/m at B = {o.B:g} Ns/m, "
                    f"f0 = {f:g} Hz, n = {nn} classifies as {s_got}{q_got}; the "
                    "boundary is not resolved in double precision"
                )


def _finish(model, region, val, B, f0, n, opts: SearchOptions) -> RegionOptimum:
    """The exact optimum at (B, f0, n), inside the region by ``safety_rel`` (re-checked
    by :func:`_recheck`)."""
    stab, quant, conv = parse_region(region)
    ks = _k_max_of(_loop(model, B, f0, n), opts.stability, verify=True)[0]
    exact, sets = _node_value(model, region, B, f0, n, ks, opts, n_theta=opts.n_theta)
    if not math.isfinite(exact):
        binding, bounds = _binding(sets, region, exact)
        return RegionOptimum(
            region, math.inf, float(B), f0, 2 * math.pi * f0, n, "unbounded", bounds
        )
    K = exact * (1.0 - opts.safety_rel)
    binding, bounds = _binding(sets, region, exact)
    irrelevant = float(B) == 0.0
    return RegionOptimum(
        region,
        K,
        float(B),
        None if irrelevant else float(f0),
        None if irrelevant else 2 * math.pi * float(f0),
        None if irrelevant else int(n),
        binding,
        bounds,
    )
