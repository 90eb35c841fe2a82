"""Vectorized classification: many spring-damper configurations of one device at once.

:func:`classify_many` gives, for arrays of (K, B, f0, n), the same answers as
:func:`hapticrig.analysis.classify` applied one configuration at a time (that
per-configuration path stays the reference), computed in batches across
configurations:

* uncoupled stability (21): the bilinear-domain polynomials P~ = P1 + B P2 and R~
  of :mod:`hapticrig.analysis.stability` are built for all rows at once with the
  same factor order and balancing; the crossing polynomial's roots come from the
  same companion matrices ``numpy.roots`` builds (batched LAPACK calls), each
  crossing is polished by the same secant steps, and the "stable at this K"
  decisions use a batched Routh-Hurwitz array; a row whose Routh array has a
  pivot too close to zero to trust is decided by the companion eigenvalues
  instead, exactly as the reference does;
* sampled-data passivity (13): Pi(theta) = (T/2) K sin((k+1/2) theta)/sin(theta/2)
  - B Re{e^{-j(k+1) theta} H(e^{j theta})^n}, the same function as
  :func:`~hapticrig.analysis.passivity.passivity_function` written without the
  cancelling factor, on a coarser frequency grid (uniform plus logarithmic near
  theta = 0) whose largest local maxima are refined by parabolic interpolation;
* ||Q||_l1 and Q(-1) (44, 52, 53) are closed forms evaluated on arrays.

The per-row work (the uncoupled boundary and the passivity supremum) runs in the
compiled kernel ``cpp/src/analysis/spring_damper_batch.cc`` (``_core.uncoupled_boundaries``,
``_core.passivity_sups``), which follows the same steps one row at a time in a tight
loop, on one thread per core; it takes the plant as (T, gain, zero offsets, pole
offsets in W = z - 1), see :func:`plant_factors`. Without it (an older ``_core``, or
``USE_KERNEL = False``) the numpy batch below runs.

The plant is the model's, with its elements (:func:`hapticrig.analysis.plant.device_plant`:
a structural mode, an amplifier lag): P~ and R~ take one factor per zero and per pole
of G(z), as the reference does, and (52)/(53) use |Q|_BAF times
:func:`~hapticrig.analysis.quantization.baf_attenuation`; each result carries the
model's ``plant_notes``.

A row the batch cannot decide with confidence (a degenerate polynomial, a
boundary that fails its root check, a degree above ``MAX_BATCH_DEGREE``) is
handed to the per-configuration path, which answers it or raises
:class:`~hapticrig.analysis.errors.BoundaryPrecisionError`; that error is
re-raised naming the row, so no batch row is silently wrong.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from types import SimpleNamespace
from typing import Any, NamedTuple

import numpy as np

from . import _validate as v
from .errors import BoundaryPrecisionError
from .plant import condition_notes, device_plant
from .quantization import baf_attenuation, baf_factor
from .stability import DEFAULT_TOLERANCES as DEFAULT_TOL

__all__ = ["ClassificationArrays", "classify", "classify_many", "uncoupled_k_max_many"]

#: Rows whose characteristic polynomial has a higher degree go to the scalar path.
MAX_BATCH_DEGREE = 24
#: Rows per vectorized chunk (bounds the memory of the frequency grids).
CHUNK_ROWS = 4096
#: A Routh pivot below this fraction of its row's scale is not trusted.
ROUTH_REL = 1e-9
_PARABOLA_STEPS = 12
_N_CANDIDATES = 3


class ClassificationArrays(NamedTuple):
    """:class:`~hapticrig.analysis.Classification` with one array entry per configuration.

    The fields and their units are those of ``Classification``; ``stability_region``
    is an array of "A"/"B"/"C" strings and ``quantization_region`` of ints 1-4.
    ``fallback`` marks the rows answered by the per-configuration path.
    ``plant_notes`` (one tuple for all rows: they share the device) says how each
    condition treats the model's plant elements, as ``Classification.plant_notes``.
    """

    sampled_data_passive: np.ndarray
    uncoupled_stable: np.ndarray
    quantization_error_passive: np.ndarray
    no_malicious_limit_cycles: np.ndarray
    no_uncoupled_limit_cycles: np.ndarray
    stability_region: np.ndarray
    quantization_region: np.ndarray
    gain_margin: np.ndarray
    l1_norm: np.ndarray
    baf_sum: np.ndarray
    w_star: np.ndarray
    k_max_uncoupled: np.ndarray
    passivity_required_damping: np.ndarray
    baf_convention: str
    fallback: np.ndarray
    plant_notes: tuple[str, ...] = ()

    def __len__(self) -> int:  # type: ignore[override]
        return int(self.l1_norm.size)

    def row(self, i: int) -> dict[str, Any]:
        """Row ``i`` as the JSON-ready dict of ``Classification.to_dict`` (non-finite -> None)."""
        out: dict[str, Any] = {}
        for key in _FIELDS:
            val = getattr(self, key)
            if key == "baf_convention":
                out[key] = val
                continue
            if key == "plant_notes":
                out[key] = list(val)
                continue
            x = val[i]
            if isinstance(x, np.bool_):
                x = bool(x)
            elif isinstance(x, np.integer):
                x = int(x)
            elif isinstance(x, np.floating):
                x = float(x)
                x = x if math.isfinite(x) else None
            elif isinstance(x, np.str_):
                x = str(x)
            out[key] = x
        return out


_FIELDS = (
    "sampled_data_passive",
    "uncoupled_stable",
    "quantization_error_passive",
    "no_malicious_limit_cycles",
    "no_uncoupled_limit_cycles",
    "stability_region",
    "quantization_region",
    "gain_margin",
    "l1_norm",
    "baf_sum",
    "w_star",
    "k_max_uncoupled",
    "passivity_required_damping",
    "baf_convention",
    "plant_notes",
)


# -- the compiled kernel (hapticrig._core, cpp/src/analysis/spring_damper_batch.cc) ----------
def _kernel():
    """The compiled kernels of _core (a namespace), or None when this _core lacks them."""
    global _KERNEL
    if _KERNEL is None:
        try:
            from .._core import (
                crossing_free_levels,
                passive_k_highs,
                passivity_sups,
                stability_upper_bounds,
                uncoupled_boundaries,
            )
        except ImportError:  # an older or absent extension: the numpy paths run
            _KERNEL = False
        else:
            _KERNEL = SimpleNamespace(
                crossing_free_levels=crossing_free_levels,
                passive_k_highs=passive_k_highs,
                passivity_sups=passivity_sups,
                stability_upper_bounds=stability_upper_bounds,
                uncoupled_boundaries=uncoupled_boundaries,
            )
    return _KERNEL or None


_KERNEL: Any = None
#: Set False to run the numpy batch instead of the compiled kernel (benchmarks, tests).
USE_KERNEL = True


def plant_factors(plant) -> tuple[float, list[complex], list[complex]] | None:
    """(gain [m/N], zero offsets, pole offsets) of G(z) = gain prod(W - z_i)/prod(W - p_j).

    Reads a plant with ``gain``/``zero_offsets``/``pole_offsets`` fields, or the rigid
    ZOH plant (b1 W + g0)/(W^2 - tr W + det); None when neither form is available or
    the plant is not strictly proper (the per-configuration path answers those).
    """
    gain = getattr(plant, "gain", None)
    if gain is not None:
        zeros = [complex(z) for z in np.ravel(plant.zero_offsets)]
    else:
        gain = getattr(plant, "b1", None)
        zo = getattr(plant, "zero_offset", None)
        if gain is None or zo is None:
            return None
        zeros = [complex(zo)]
    poles = [complex(p) for p in np.ravel(plant.pole_offsets)]
    vals = [gain, *zeros, *poles]
    if len(poles) <= len(zeros) or not all(np.isfinite(complex(x)) for x in vals) or gain == 0:
        return None
    return float(gain), zeros, poles


def _use_kernel(plant):
    kern = _kernel() if USE_KERNEL else None
    if kern is None:
        return None, None
    fac = plant_factors(plant)
    return (kern, fac) if fac is not None else (None, None)


def _passivity_grid(k: int, n: int) -> np.ndarray:
    G1 = 96 + 12 * (k + n)
    return np.unique(np.concatenate([np.linspace(0.0, math.pi, G1), np.geomspace(1e-6, 0.1, 48)]))


# -- inputs -----------------------------------------------------------------------------------
def _inputs(K, B, f0, n, where) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Broadcast and validate; errors name the first offending row and the fix."""
    Ka = np.asarray(K, dtype=float)
    Ba = np.asarray(B, dtype=float)
    na_raw = np.asarray(n)
    f0a = np.asarray(np.where(np.equal(f0, None), np.nan, f0), dtype=float)
    try:
        Ka, Ba, f0a, na_raw = np.broadcast_arrays(Ka, Ba, f0a, na_raw)
    except ValueError:
        raise ValueError(
            f"K, B, f0 and n must have one shape or broadcast to one, got shapes "
            f"{np.shape(K)}, {np.shape(B)}, {np.shape(f0)}, {np.shape(n)}"
        ) from None
    Ka, Ba, f0a = (np.ravel(x).astype(float) for x in (Ka, Ba, f0a))
    nf = np.ravel(na_raw).astype(float)
    for arr, name, unit in ((Ka, "virtual stiffness K", "N/m"), (Ba, "virtual damping B", "Ns/m")):
        bad = np.flatnonzero(~np.isfinite(arr))
        if bad.size:
            i = int(bad[0])
            raise ValueError(f"{where(i)}: {name} must be a finite number, got {arr[i]} {unit}")
    badn = np.flatnonzero(~np.isfinite(nf) | (nf != np.round(nf)) | (nf < 0))
    if badn.size:
        i = int(badn[0])
        raise ValueError(
            f"{where(i)}: filter order n must be an integer >= 0 (0 = no filter), got {nf[i]!r}"
        )
    na = nf.astype(int)
    need = (na > 0) & ~np.isfinite(f0a)
    if np.any(need):
        i = int(np.flatnonzero(need)[0])
        raise ValueError(
            f"{where(i)}: cut-off frequency f0 is required for filter order n = {na[i]}; "
            "give f0 in Hz, or n = 0 for no filter"
        )
    badf = (na > 0) & ~(f0a > 0)
    if np.any(badf):
        i = int(np.flatnonzero(badf)[0])
        raise ValueError(
            f"{where(i)}: cut-off frequency f0 must be positive, got {f0a[i]} Hz "
            "(use n = 0 for no filter)"
        )
    f0a = np.where(na > 0, f0a, np.nan)
    return Ka, Ba, f0a, na


# -- the bilinear-domain loop polynomials, all rows of one (device, n) ------------------------
def _scaled(d: np.ndarray, T: float) -> tuple[np.ndarray, np.ndarray]:
    return -d / T, 1.0 + d / 2.0


def _unscaled(d, T: float) -> tuple[Any, Any]:
    return -d, T * (2.0 + d) / 2.0


def _bprod(factors: list[tuple[Any, Any]], s0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Batched :func:`stability._balanced_prod`: rows (M, len+1) ascending, log-scales (M,)."""
    M = s0.size
    out = np.zeros((M, len(factors) + 1), dtype=complex)
    out[:, 0] = 1.0
    log_scale = np.zeros(M)
    for i, (f0, f1) in enumerate(factors):
        g0 = np.broadcast_to(np.asarray(f0, dtype=complex), (M,))
        g1 = np.asarray(f1, dtype=complex) * s0
        nrm = np.maximum(np.abs(g0), np.abs(g1))
        log_scale += np.log(nrm)
        g0, g1 = g0 / nrm, g1 / nrm
        prev = out[:, : i + 1].copy()
        out[:, : i + 1] = prev * g0[:, None]
        out[:, 1 : i + 2] += prev * g1[:, None]
    return out, log_scale


class _BatchLoop:
    """P~, R~ and the crossing function F(theta) for rows sharing a device and a filter order."""

    def __init__(self, plant, B: np.ndarray, oma: np.ndarray, n: int, k: int, T: float) -> None:
        e = 1 if n == 0 else 0
        M = B.size
        self.plant, self.B, self.oma, self.n, self.k, self.T = plant, B, oma, n, k, T
        da = -oma
        # G = gain prod(W - zeros)/prod(W - poles): one factor per zero and per pole
        # (stability._Loop), padded to a common degree by (1 - w) factors
        zs = [_unscaled(complex(dz), T) for dz in plant.zero_offsets]
        pads = plant.order - len(zs) + k
        t1 = [_scaled(np.full(M, d), T) for d in plant.pole_offsets]
        t1 += [_scaled(da, T)] * n + [_unscaled(-1.0, T)] * (k + e)
        t2 = [*zs, _scaled(np.zeros(M), T)]
        t2 += [_unscaled(-1.0, T)] * (n - 1 + e) + [(1.0, -T / 2.0)] * pads
        r = [*zs] + [_scaled(da, T)] * n
        r += [_unscaled(-1.0, T)] * e + [(1.0, -T / 2.0)] * pads
        logs = np.zeros(M)
        count = np.zeros(M)
        for f0, f1 in t1:
            f0b = np.broadcast_to(np.asarray(f0, dtype=complex), (M,))
            f1b = np.broadcast_to(np.asarray(f1, dtype=complex), (M,))
            with np.errstate(divide="ignore", invalid="ignore"):
                mag = np.where(f1b != 0, np.abs(f0b / np.where(f1b != 0, f1b, 1.0)), np.inf)
            use = np.isfinite(mag) & (mag > 0)
            logs += np.where(use, np.log(np.where(use, mag, 1.0)), 0.0)
            count += use
        self.s0 = np.where(count > 0, np.exp(logs / np.maximum(count, 1)), 1.0 / T)
        p1, l1 = _bprod(t1, self.s0)
        p2, l2 = _bprod(t2, self.s0)
        pr, lr = _bprod(r, self.s0)
        c2_unit = (plant.gain / T**plant.order) * (oma / T) ** n
        cr = plant.gain / T**plant.order
        with np.errstate(over="ignore", under="ignore", invalid="ignore"):
            s2 = c2_unit * np.exp(l2 - l1)
            sr = cr * np.exp(lr - l1)
            self.P = np.real(p1) + B[:, None] * np.real(s2[:, None] * p2)
            self.R = np.real(sr[:, None] * pr)
        self.bad = ~(np.all(np.isfinite(self.P), axis=1) & np.all(np.isfinite(self.R), axis=1))
        self.bad |= ~(np.isfinite(s2) & np.isfinite(sr))
        self.N = self.P.shape[1] - 1

    def F(self, theta: np.ndarray, rows: np.ndarray) -> np.ndarray:
        """K at which z = e^{j theta} is a closed-loop pole (see stability._Loop.F)."""
        W = np.expm1(1j * theta)
        zk = np.exp(1j * self.k * theta)
        z = 1.0 + W
        dmp = W / (self.T * z)
        if self.n:
            oma = self.oma[rows]
            dmp = dmp * (oma * z / (W + oma)) ** self.n
        damper = np.exp(-1j * self.k * theta) * (self.B[rows] * dmp) * zk
        return -(zk * self.plant.inverse_at_offset(W) + damper)


def _companion_roots(desc: np.ndarray) -> np.ndarray:
    """Roots of each row (descending coefficients, non-zero first and last), as numpy.roots."""
    M, L = desc.shape
    d = L - 1
    if d < 1:
        return np.zeros((M, 0), dtype=complex)
    A = np.zeros((M, d, d), dtype=desc.dtype)
    A[:, 0, :] = -desc[:, 1:] / desc[:, :1]
    if d > 1:
        idx = np.arange(d - 1)
        A[:, idx + 1, idx] = 1.0
    return np.linalg.eigvals(A)


def _routh(c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Hurwitz test of each row of ascending real coefficients: (stable, trusted).

    All roots in Re s < 0 iff the first column of the Routh array has one sign;
    a pivot smaller than ``ROUTH_REL`` times its row's largest entry is not trusted.
    """
    desc = c[:, ::-1]
    M, L = desc.shape
    r0 = desc[:, 0::2].copy()
    r1 = desc[:, 1::2].copy()
    w = r0.shape[1]
    if r1.shape[1] < w:
        r1 = np.concatenate([r1, np.zeros((M, w - r1.shape[1]))], axis=1)
    sign = np.sign(r0[:, 0])
    trusted = r0[:, 0] != 0
    stable = np.ones(M, dtype=bool)
    for _ in range(L - 1):
        piv = r1[:, 0]
        scale = np.max(np.abs(r1), axis=1)
        ok = np.abs(piv) > ROUTH_REL * np.maximum(scale, np.max(np.abs(r0), axis=1) * 1e-300)
        trusted &= ok & (scale > 0)
        stable &= np.sign(piv) == sign
        safe = np.where(piv != 0, piv, 1.0)
        nxt = np.zeros_like(r0)
        nxt[:, :-1] = r0[:, 1:] - (r0[:, :1] / safe[:, None]) * r1[:, 1:]
        r0, r1 = r1, nxt
    return stable, trusted


def _stable(loop: _BatchLoop, rows: np.ndarray, K: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Stable at K for each of ``rows``: (stable, decided); undecided rows go to the scalar path."""
    c = loop.P[rows] + K[:, None] * loop.R[rows]
    decided = (c[:, -1] != 0) & (c[:, 0] != 0) & np.all(np.isfinite(c), axis=1)
    st, trusted = _routh(np.where(decided[:, None], c, 1.0))
    eig = decided & ~trusted
    if np.any(eig):
        idx = np.flatnonzero(eig)
        s = _companion_roots(c[idx, ::-1])
        st[idx] = np.max(s.real, axis=1) < 0.0
    return st & decided, decided


def _polish(loop: _BatchLoop, theta: np.ndarray, rows: np.ndarray, steps: int) -> np.ndarray:
    """The secant refinement of stability._Loop._polish, row by row in parallel."""
    th0 = theta.copy()
    act = (th0 > 0.0) & (th0 < math.pi)
    x0, x1 = th0.copy(), th0 * (1.0 + 1e-7)
    f0 = loop.F(x0, rows).imag
    f1 = loop.F(x1, rows).imag
    for _ in range(steps):
        act &= f1 != f0
        with np.errstate(divide="ignore", invalid="ignore"):
            x2 = x1 - f1 * (x1 - x0) / np.where(act, f1 - f0, 1.0)
        act &= (x2 > 0.0) & (x2 < math.pi) & ~(np.abs(x2 - th0) > 0.05 * th0 + 1e-12)
        if not np.any(act):
            break
        x0 = np.where(act, x1, x0)
        f0 = np.where(act, f1, f0)
        x1 = np.where(act, x2, x1)
        f1 = np.where(act, loop.F(x1, rows).imag, f1)
    valid = (th0 > 0.0) & (th0 < math.pi)
    better = np.abs(f1) <= np.abs(loop.F(th0, rows).imag)
    return np.where(valid & better, x1, th0)


def _k_max(
    loop: _BatchLoop, K: np.ndarray | None, verify: bool = True, polish: int = 3
) -> tuple[np.ndarray, ...]:
    """(k_max, theta*, stable at K, decided) per row, as stability._k_max_of + _verify.

    ``K`` None skips the stability check at K (then "stable" is all False).
    """
    M = loop.B.size
    P, R = loop.P, loop.R
    allrows = np.arange(M)
    decided = ~loop.bad
    cands: list[np.ndarray] = []
    thetas: list[np.ndarray] = []
    with np.errstate(divide="ignore", invalid="ignore"):
        cands.append(np.where(R[:, 0] != 0, -P[:, 0] / R[:, 0], np.nan))
        thetas.append(np.zeros(M))
        cands.append(np.where(R[:, -1] != 0, -P[:, -1] / R[:, -1], np.nan))
        thetas.append(np.full(M, math.pi))
    n1 = P.shape[1]
    sgn_e = (-1.0) ** np.arange((n1 + 1) // 2)
    sgn_o = (-1.0) ** np.arange(n1 // 2)
    Pe, Po = P[:, 0::2] * sgn_e, P[:, 1::2] * sgn_o
    Re, Ro = R[:, 0::2] * sgn_e, R[:, 1::2] * sgn_o
    a = np.zeros((M, Po.shape[1] + Re.shape[1] - 1))
    for i in range(Po.shape[1]):
        a[:, i : i + Re.shape[1]] += Po[:, i : i + 1] * Re
    b = np.zeros((M, Pe.shape[1] + Ro.shape[1] - 1))
    for i in range(Pe.shape[1]):
        b[:, i : i + Ro.shape[1]] += Pe[:, i : i + 1] * Ro
    w = max(a.shape[1], b.shape[1])
    S = np.zeros((M, w))
    S[:, : a.shape[1]] += a
    S[:, : b.shape[1]] -= b
    # numpy.polynomial.polysub trims trailing zeros and stability.crossings drops the
    # lambda = 0 roots; rows where either happens are rare and go to the scalar path.
    ok = (S[:, 0] != 0) & (S[:, -1] != 0) & np.all(np.isfinite(S), axis=1)
    decided &= ok
    if w > 1:
        lam = _companion_roots(np.where(ok[:, None], S, 1.0)[:, ::-1])
        real = (lam.real > 0) & (np.abs(lam.imag) <= 1e-6 * np.abs(lam)) & ok[:, None]
        for jcol in range(lam.shape[1]):
            rows = np.flatnonzero(real[:, jcol])
            kc = np.full(M, np.nan)
            tc = np.full(M, np.nan)
            if rows.size:
                L = lam[rows, jcol].real
                th = 2.0 * np.arctan(np.sqrt(L) * loop.s0[rows] * loop.T / 2.0)
                if polish:
                    th = _polish(loop, th, rows, polish)
                Fv = loop.F(th, rows)
                good = np.abs(Fv.imag) <= 1e-6 * np.abs(Fv) + 1e-300
                kc[rows] = np.where(good, Fv.real, np.nan)
                tc[rows] = th
            cands.append(kc)
            thetas.append(tc)
    C = np.stack(cands, axis=1)
    TH = np.stack(thetas, axis=1)
    C = np.where((C > 0) & np.isfinite(C), C, np.inf)
    # sort by K (stable sort keeps the reference's first-found theta for equal K)
    order = np.argsort(C, axis=1, kind="stable")
    C = np.take_along_axis(C, order, axis=1)
    TH = np.take_along_axis(TH, order, axis=1)
    # de-duplicate K within 1e-12 relative (the first of a run is kept)
    keep = np.ones(C.shape, dtype=bool)
    last = C[:, 0].copy()
    for j in range(1, C.shape[1]):
        with np.errstate(invalid="ignore"):
            dup = np.isfinite(C[:, j]) & (np.abs(C[:, j] - last) <= 1e-12 * C[:, j])
        keep[:, j] = ~dup
        last = np.where(dup, last, C[:, j])
    C = np.where(keep, C, np.inf)
    order = np.argsort(C, axis=1, kind="stable")
    C = np.take_along_axis(C, order, axis=1)
    TH = np.take_along_axis(TH, order, axis=1)
    loop.first_k, loop.first_theta = C[:, 0].copy(), TH[:, 0].copy()
    # first stable interval from K = 0+: walk the edges 0, k1, k2, ..., inf
    k_max = np.zeros(M)
    theta = np.full(M, np.nan)
    going = decided.copy()
    lo = np.zeros(M)
    for j in range(C.shape[1] + 1):
        if not np.any(going):
            break
        hi = C[:, j] if j < C.shape[1] else np.full(M, np.inf)
        mid = np.where(np.isinf(hi), np.where(lo == 0.0, 1.0, 2.0 * lo), 0.5 * (lo + hi))
        rows = np.flatnonzero(going)
        st, dec = _stable(loop, rows, mid[rows])
        decided[rows[~dec]] = False
        stop = rows[~st | ~dec]
        adv = rows[st & dec]
        going[stop] = False
        k_max[adv] = hi[adv]
        theta[adv] = TH[adv, j] if j < C.shape[1] else np.nan
        if j < C.shape[1]:
            fin = np.isinf(hi[adv])
            going[adv[fin]] = False
            theta[adv[fin]] = np.nan
        else:
            going[adv] = False
        lo = np.where(going, hi, lo)
    theta = np.where(np.isfinite(k_max) & (k_max > 0), theta, np.nan)
    # the reference verifies K_max by root checks at K_max (1 -/+ 1e-6); a row that
    # fails goes to the scalar path (which warns or raises exactly as it would)
    chk = np.flatnonzero(decided & np.isfinite(k_max) & (k_max > 0)) if verify else []
    if len(chk):
        s_lo, d_lo = _stable(loop, chk, k_max[chk] * (1 - 1e-6))
        s_hi, d_hi = _stable(loop, chk, k_max[chk] * (1 + 1e-6))
        decided[chk[~(d_lo & d_hi & s_lo & ~s_hi)]] = False
    if K is None:
        return k_max, theta, np.zeros(M, dtype=bool), decided
    st, dec = _stable(loop, allrows, K)
    decided &= dec
    return k_max, theta, st, decided


def uncoupled_k_max_many(
    model,
    B,
    f0,
    n: int,
    *,
    verify: bool = True,
    polish_steps: int = 3,
    with_first_crossing: bool = False,
) -> tuple[np.ndarray, ...]:
    """Uncoupled K_max [N/m] and its crossing frequency w* [rad/s] at many (B, f0) nodes.

    Parameters
    ----------
    model : hapticrig.DeviceModel
    B, f0 : array_like
        Virtual damping [Ns/m] and cut-off [Hz] of each node (same shape).
    n : int
        Filter order (>= 1) shared by the nodes.
    verify : bool
        Root-check each K_max at K_max (1 -/+ 1e-6) as the scalar path does.
    polish_steps : int
        Secant steps refining each crossing (``StabilityTolerances.polish_steps``).
    with_first_crossing : bool
        Also return the frequency [rad/s] of the smallest positive crossing K (nan
        if none), a pole on |z| = 1 whatever the stability below it.

    Returns
    -------
    k_max, w_star : numpy.ndarray
        As :func:`~hapticrig.analysis.uncoupled_k_max` node by node (rows the batch
        cannot decide are computed by that scalar path).
    """
    from .stability import _k_max_of, _loop

    _m, _b, _c, _d, T, k = v.model_params(model)
    Ba = np.ravel(np.asarray(B, dtype=float))
    fa = np.ravel(np.asarray(f0, dtype=float))
    x = 2.0 * math.pi * fa * T
    oma = -np.expm1(-x)
    plant = device_plant(model)
    km = np.empty(Ba.size)
    th = np.empty(Ba.size)
    first = np.full(Ba.size, np.nan)
    kern, fac = _use_kernel(plant)
    tol = DEFAULT_TOL._replace(polish_steps=polish_steps)
    if kern is not None:
        kk, tt, fk, ft, _st, dec = kern.uncoupled_boundaries(
            T, *fac, k, int(n), Ba, oma, None, polish_steps=polish_steps, verify=verify,
            max_degree=MAX_BATCH_DEGREE,
        )  # fmt: skip
        km[:], th[:] = kk, tt / T
        first[:] = np.where(np.isfinite(fk), ft / T, np.nan)
        for i in np.flatnonzero(~dec):
            km[i], th[i] = _k_max_of(_loop(model, Ba[i], fa[i], n), tol, verify=verify)
        chunks = []
    else:
        chunks = range(0, Ba.size, CHUNK_ROWS)
    for start in chunks:
        sl = slice(start, start + CHUNK_ROWS)
        loop = _BatchLoop(plant, Ba[sl], oma[sl], int(n), k, T)
        kk, tt, _st, dec = _k_max(loop, None, verify=verify, polish=polish_steps)
        km[sl], th[sl] = kk, tt / T
        first[sl] = np.where(np.isfinite(loop.first_k), loop.first_theta / T, np.nan)
        for i in np.flatnonzero(~dec) + start:
            km[i], th[i] = _k_max_of(_loop(model, Ba[i], fa[i], n), tol, verify=verify)
    if with_first_crossing:
        return km.reshape(np.shape(B)), th.reshape(np.shape(B)), first.reshape(np.shape(B))
    return km.reshape(np.shape(B)), th.reshape(np.shape(B))


# -- passivity (13) ---------------------------------------------------------------------------
def _pi(K, B, a_omt, n, k, T, theta):
    """Pi(theta) [Ns/m] for rows (broadcast (M, 1) against theta (M, G) or (G,))."""
    th = np.asarray(theta)
    half = 0.5 * th
    s = np.sin(half)
    with np.errstate(divide="ignore", invalid="ignore"):
        dk = np.where(th == 0.0, 2.0 * k + 1.0, np.sin((k + 0.5) * th) / np.where(s == 0, 1.0, s))
    spring = 0.5 * T * K * dk
    if n == 0:
        hn = 1.0 + 0j
    else:
        a, oma = a_omt
        hn = (oma / (1.0 - a * np.exp(-1j * th))) ** n
    damper = B * np.real(np.exp(-1j * (k + 1) * th) * hn)
    return spring - damper


def _passivity_sup(K, B, a, oma, n, k, T) -> np.ndarray:
    """sup_theta Pi(theta) per row: the largest grid maxima refined by parabolic steps."""
    M = K.size
    grid = _passivity_grid(k, n)
    Kc, Bc, ac, omac = K[:, None], B[:, None], a[:, None], oma[:, None]

    def f(th):
        return _pi(Kc, Bc, (ac, omac), n, k, T, th)

    vals = f(grid[None, :])
    best = np.max(vals, axis=1)
    G = grid.size
    score = vals.copy()
    score[:, 1:] = np.where(vals[:, 1:] >= vals[:, :-1], score[:, 1:], -np.inf)
    score[:, :-1] = np.where(vals[:, :-1] >= vals[:, 1:], score[:, :-1], -np.inf)
    rows = np.arange(M)
    cands = []
    for _ in range(_N_CANDIDATES):
        i = np.argmax(score, axis=1)
        cands.append(np.where(np.isfinite(score[rows, i]), i, -1))
        score[rows, i] = -np.inf
    idx = np.stack(cands, axis=1)  # (M, C); -1 = no candidate
    valid = idx >= 0
    mid = np.clip(idx, 1, G - 2)
    x0, x1, x2 = grid[mid - 1], grid[mid], grid[mid + 1]
    f0, f1, f2 = (np.take_along_axis(vals, j, axis=1) for j in (mid - 1, mid, mid + 1))
    # safeguarded successive parabolic interpolation, keeping x1 the best of the three
    for _ in range(_PARABOLA_STEPS):
        d0, d2 = x1 - x0, x1 - x2
        num = d0 * d0 * (f1 - f2) - d2 * d2 * (f1 - f0)
        den = d0 * (f1 - f2) - d2 * (f1 - f0)
        with np.errstate(divide="ignore", invalid="ignore"):
            u = x1 - 0.5 * num / den
        bad = ~np.isfinite(u) | (u <= x0) | (u >= x2) | (u == x1)
        u = np.where(bad, np.where(x2 - x1 > x1 - x0, 0.5 * (x1 + x2), 0.5 * (x0 + x1)), u)
        fu = f(u)
        left = u < x1
        up = fu >= f1
        nx0 = np.where(left, np.where(up, x0, u), np.where(up, x1, x0))
        nx2 = np.where(left, np.where(up, x1, x2), np.where(up, x2, u))
        nf0 = np.where(left, np.where(up, f0, fu), np.where(up, f1, f0))
        nf2 = np.where(left, np.where(up, f1, f2), np.where(up, f2, fu))
        x1, f1 = np.where(up, u, x1), np.where(up, fu, f1)
        x0, x2, f0, f2 = nx0, nx2, nf0, nf2
    ref = np.where(valid, np.maximum(np.maximum(f0, f1), f2), -np.inf)
    return np.maximum(best, np.max(ref, axis=1))


# -- l1 norm and back-and-forth sum -----------------------------------------------------------
def _negbin_max(n: int, a: np.ndarray, oma: np.ndarray) -> np.ndarray:
    """max_j (1-a)^n C(j+n-1, n-1) a^j per row (see transfer_function._negbin_max)."""
    if n == 1:
        return oma**n
    out = np.zeros(a.size)
    zero = a == 0.0
    with np.errstate(divide="ignore", invalid="ignore"):
        mode = (n - 1) * a / oma
        la = np.log(np.where(zero, 1.0, a))
        l1a = np.log(oma)
        lgn = math.lgamma(n)
        for d in (-1, 0, 1, 2):
            j = np.maximum(0.0, np.floor(mode) + d)
            # lgamma(j + n) - lgamma(j + 1) = log((j + 1) ... (j + n - 1))
            lp = np.zeros(a.size)
            for i in range(1, n):
                lp += np.log(j + i)
            lh = n * l1a + lp - lgn + j * la
            out = np.maximum(out, np.exp(lh))
    return np.where(zero, oma**n, out)


# -- the public entry -------------------------------------------------------------------------
def classify_many(
    model,
    K,
    B,
    f0,
    n,
    *,
    baf_convention: str = "abs",
    n_theta: int | None = None,
    labels: Sequence[str] | None = None,
) -> ClassificationArrays:
    """Classify arrays of configurations (K [N/m], B [Ns/m], f0 [Hz], n) for one device.

    Parameters
    ----------
    model : hapticrig.DeviceModel
    K, B : array_like
        Virtual stiffness [N/m] and damping [Ns/m], broadcast together with f0, n.
    f0 : array_like
        Cut-off [Hz]; NaN or None (or n = 0) means no filter.
    n : array_like of int
        Filter order (0 = none).
    baf_convention : {"abs", "table1", "printed"}
    n_theta : int, optional
        Frequency grid of the per-configuration fallback (its default otherwise).
    labels : sequence of str, optional
        How error messages name each row (default "row i", counted from 0).

    Returns
    -------
    ClassificationArrays
        Flattened, one entry per configuration.

    Raises
    ------
    ValueError
        A bad input, naming its row.
    BoundaryPrecisionError
        A row that double precision cannot resolve, naming the row.
    """
    from .regions import classify

    _m, b, c, delta, T, k = v.model_params(model)
    frac, use_abs = baf_factor(baf_convention)

    def where(i: int) -> str:
        return f"row {i}" if labels is None else labels[i]

    Ka, Ba, f0a, na = _inputs(K, B, f0, n, where)
    M = Ka.size
    plant = device_plant(model)
    a = np.zeros(M)
    oma = np.ones(M)
    filt = na > 0
    x = 2.0 * math.pi * f0a[filt] * T
    a[filt] = np.exp(-x)
    oma[filt] = -np.expm1(-x)

    stable = np.zeros(M, dtype=bool)
    k_max = np.zeros(M)
    theta = np.full(M, np.nan)
    need = np.zeros(M)
    l1 = np.zeros(M)
    dbaf = np.zeros(M)
    fallback = np.zeros(M, dtype=bool)
    kern, fac = _use_kernel(plant)
    for nn in np.unique(na):
        nn = int(nn)
        degree = plant.order + nn + k + (1 if nn == 0 else 0)
        idx_n = np.flatnonzero(na == nn)
        if degree > MAX_BATCH_DEGREE:
            fallback[idx_n] = True
            continue
        if kern is not None:
            Ki, Bi, ai, omai = Ka[idx_n], Ba[idx_n], a[idx_n], oma[idx_n]
            km, th, _fk, _ft, st, dec = kern.uncoupled_boundaries(
                T, *fac, k, nn, Bi, omai, Ki, max_degree=MAX_BATCH_DEGREE
            )
            k_max[idx_n], theta[idx_n], stable[idx_n] = km, th, st
            fallback[idx_n[~dec]] = True
            need[idx_n] = kern.passivity_sups(T, k, nn, Ki, Bi, ai, omai, _passivity_grid(k, nn))
        for start in range(0, idx_n.size, CHUNK_ROWS) if kern is None else ():
            idx = idx_n[start : start + CHUNK_ROWS]
            loop = _BatchLoop(plant, Ba[idx], oma[idx], nn, k, T)
            km, th, st, dec = _k_max(loop, Ka[idx])
            k_max[idx], theta[idx], stable[idx] = km, th, st
            fallback[idx[~dec]] = True
            need[idx] = _passivity_sup(Ka[idx], Ba[idx], a[idx], oma[idx], nn, k, T)
        if nn == 0:
            l1[idx_n] = np.abs(Ka[idx_n] + Ba[idx_n] / T) + np.abs(Ba[idx_n]) * (1.0 / T)
            dbaf[idx_n] = 2.0 / T
        else:
            h0 = oma[idx_n] ** nn
            hmax = _negbin_max(nn, a[idx_n], oma[idx_n])
            g0, tail = h0 / T, (2.0 * hmax - h0) / T
            l1[idx_n] = np.abs(Ka[idx_n] + Ba[idx_n] * g0) + np.abs(Ba[idx_n]) * tail
            t = oma[idx_n] / (1.0 + a[idx_n])
            dbaf[idx_n] = 2.0 / T * t**nn
    baf = (-1.0) ** k * (Ka + Ba * dbaf)
    passive = b > need
    w_star = theta / T
    with np.errstate(divide="ignore", invalid="ignore"):
        gm = np.where(np.isinf(k_max), np.inf, np.where(Ka > 0, k_max / Ka, np.inf))
    # an amplifier lag shrinks the alternating force reaching the device (regions.classify)
    bafv = (np.abs(baf) if use_abs else baf) * baf_attenuation(model)
    qp = c > l1 * delta
    nm = c > bafv * frac * delta
    nu = c + b * delta / T > bafv * frac * delta

    for i in np.flatnonzero(fallback):
        fi = None if na[i] == 0 else float(f0a[i])
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("default")
                kw = {} if n_theta is None else {"n_theta": n_theta}
                r = classify(
                    model, float(Ka[i]), float(Ba[i]), fi, int(na[i]),
                    baf_convention=baf_convention, **kw,
                )  # fmt: skip
        except BoundaryPrecisionError as exc:
            raise BoundaryPrecisionError(f"{where(i)}: {exc}") from None
        except ValueError as exc:
            raise ValueError(f"{where(i)}: {exc}") from None
        passive[i], stable[i], qp[i], nm[i], nu[i] = r[:5]
        gm[i], l1[i], baf[i], w_star[i], k_max[i], need[i] = r[7:13]
    srg = np.where(passive & stable, "A", np.where(stable, "B", "C"))
    qrg = np.where(qp, 1, np.where(nm, 2, np.where(nu, 3, 4)))
    return ClassificationArrays(
        passive,
        stable,
        qp,
        nm,
        nu,
        srg,
        qrg,
        gm,
        l1,
        baf,
        w_star,
        k_max,
        need,
        baf_convention,
        fallback,
        tuple(f"{cond}: {note}" for cond, note in condition_notes(model).items()),
    )


def _damper_parts(f0: np.ndarray, n: int, T: float) -> tuple[np.ndarray, ...]:
    """(g(0), sum_{j>=1} |g(j)|, D(-1) H(-1)^n) of the damper kernel per f0 [1/s]."""
    x = 2.0 * math.pi * np.asarray(f0, dtype=float) * T
    a, oma = np.exp(-x), -np.expm1(-x)
    h0 = oma**n
    hmax = _negbin_max(n, a, oma)
    return h0 / T, (2.0 * hmax - h0) / T, 2.0 / T * (oma / (1.0 + a)) ** n


def classify(
    model,
    K,
    B,
    f0,
    n,
    *,
    baf_convention: str = "abs",
    n_theta: int | None = None,
):
    """Classify one configuration, or arrays of them, for a device model.

    Scalar K [N/m], B [Ns/m], f0 [Hz], n go to the per-configuration reference path,
    :func:`hapticrig.analysis.regions.classify`, and return its ``Classification``;
    when any of them is an array the configurations are classified together by
    :func:`classify_many` and a :class:`ClassificationArrays` is returned (the same
    answers, row by row).
    """
    if any(np.ndim(x) > 0 for x in (K, B, f0, n)):
        return classify_many(model, K, B, f0, n, baf_convention=baf_convention, n_theta=n_theta)
    from .regions import classify as classify_one

    kw = {} if n_theta is None else {"n_theta": n_theta}
    return classify_one(model, K, B, f0, n, baf_convention=baf_convention, **kw)
