"""Global, certified stiffest rendering: branch-and-bound over (B, f0) per filter order.

For a region such as A1, B1 or B2, :func:`certified_optimum` finds the largest K
over the box B in [B_lo, B_hi] (B_lo >= 0), f0 in [f_lo, f_hi], n in the given
orders, to a relative tolerance, and returns the gap it proved: every box of
the partition left unexplored has an upper bound of K at most
(1 + certified_gap) times the returned K.

Upper bounds of K over a box [B_lo, B_hi] x [f_lo, f_hi] (a = exp(-2 pi f0 T)
decreases with f0; the box in a is [a_lo, a_hi]) use these facts:

1. Quantization (44), (52), (53), closed forms. With B >= 0 the upper end of
   (44) is c/Delta - 2 B h_max(a)/T, h_max(a) = max_j h_j(a), h_j(a) =
   (1-a)^n C(j+n-1, n-1) a^j. Each h_j is log-concave in a (n log(1-a) + j log a),
   so on [a_lo, a_hi] it is at least min(h_j(a_lo), h_j(a_hi)); hence
   h_max >= max_j min(h_j(a_lo), h_j(a_hi)) on the box, and the bound is its
   value at B_lo. The back-and-forth sum's damper part (2/T) tanh(w0 T/2)^n
   increases with f0, so the (52)/(53) upper ends are largest at (B_lo, f_lo).
2. Sampled-data passivity (13), for the A regions (A is inside the passive set).
   Pi(theta) = K pi_K(theta) + B pi_B(theta, a) with pi_K = (T/2) sin((k+1/2)
   theta)/sin(theta/2); at every theta with pi_K > 0 the passive K is below
   (b - B pi_B)/pi_K, so any finite set of theta bounds it. pi_B =
   -Re{e^{-j(k+1) theta} H^n}, H = (1-a)/(1 - a e^{-j theta}) is Lipschitz in a:
   |dH/da| = 2 sin(theta/2)/|e^{j theta} - a|^2, |H| <= (1-a_lo)/min_a|e^{j theta} - a|,
   so |H^n(a) - H^n(a_c)| <= n |H|^{n-1} |dH/da| |a - a_c|; the bound is affine in
   B, largest at an end of [B_lo, B_hi].
3. Uncoupled stability (21), for the B regions. z = e^{j theta} is a closed-loop
   pole at K = F(theta) = -(e^{jk theta}/G + B D H^n) when Im F(theta) = 0, and K_max
   is at most every positive such K (the loop is not stable there). If Im F has
   one strict sign at theta_1 and the other at theta_2 for every (B, a) in the box
   (Im F is affine in B and Lipschitz in a at fixed theta), a crossing lies in
   (theta_1, theta_2) for each of them (intermediate values), and its K is at most
   Re F at the centre plus a radius from bounds of |dF/dtheta|, |dF/dB| = |D H^n|,
   |dF/da| on the arc (closed forms: distances from the plant zero, the filter pole
   and z = 1 to the arc). The bracket is centred on the centre's own crossing
   theta*; several widths are tried. The crossing at z = -1, K_pi = -(G(-1)^-1 (-1)^k
   + B (2/T) tanh(w0 T/2)^n), is monotone in B and f0 and bounds K_max when positive.

Every bound is inflated by a relative 1e-9 against rounding. Lower bounds are
values at box centres (uncoupled K_max from :mod:`hapticrig.analysis.batch`,
passive range from a refined frequency grid); the returned point is recomputed
and re-classified by the exact per-point path (:func:`hapticrig.analysis.search`).
The facts are checked numerically in ``tests/python/analysis/test_certified.py``.

Plant elements (issue 14; :func:`hapticrig.analysis.plant.device_plant`). Facts 1-3
carry over to a plant with a structural mode or an amplifier lag, with these
changes: the (52)/(53) budgets are divided by the lag's attenuation of |Q|_BAF
(:func:`hapticrig.analysis.quantization.baf_attenuation`, constant over a box); (13)
does not involve the plant, so fact 2 is unchanged; and fact 3's arc bounds are
taken from the factored G(z) = gain prod(W - z_i)/prod(W - p_j): on an arc
|W - W_c| <= dtheta, |W - p| <= |W_c - p| + dtheta and |W - z| >= |W_c - z| - dtheta,
which bound |1/G| and |d(1/G)/dW| = |1/G| |sum 1/(W - p) - sum 1/(W - z)| (an arc
that comes within dtheta of a zero, e.g. a lightly damped anti-resonance, gets no
bound and is never certified). With elements the A-region centre values also take
the uncoupled K_max (with an amplifier lag, passivity (13) no longer implies
stability) and their upper bounds fact 3's bound as well (A lies inside the stable
set). The compiled fact-3 kernels take the factored G(z) for such plants (the same
bounds as the Python references).

The box bounds of fact 3, the crossing levels of the low-K_max certificate and the
passive top at box centres are compiled (``cpp/src/analysis/crossing_bounds.cc``:
``_core.stability_upper_bounds``, ``_core.crossing_free_levels``,
``_core.passive_k_highs``); the Python functions here (``_stab_upper_py``,
``_crossing_free_above``, ``_passive_hi_many_py``) are their references, compared in
the tests (``USE_KERNEL = False`` runs them).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from . import _validate as v
from .plant import device_plant
from .quantization import baf_attenuation, baf_factor
from .regions import parse_region

__all__ = ["CertifiedOptimum", "certified_optimum"]

_INFLATE = 1e-9
_N_INIT_B, _N_INIT_F = 4, 8
_SPLIT_BATCH = 128
_SUB_ARCS = 8


class CertifiedOptimum(NamedTuple):
    """Best (K [N/m], B [Ns/m], f0 [Hz], n) found and the proven relative gap."""

    K: float
    B: float
    f0: float
    n: int
    upper_bound: float
    certified_gap: float
    n_boxes: int


class _Dev:
    def __init__(self, model) -> None:
        _m, self.b, self.c, self.delta, self.T, self.k = v.model_params(model)
        self.model = model
        self.plant = device_plant(model)
        #: the rigid second-order plant (closed-form arc bounds, compiled kernels)
        self.rigid = self.plant.elements.rigid
        #: factor of |Q|_BAF in (52)/(53) (amplifier lag; 1 without)
        self.att = baf_attenuation(model)
        th = np.unique(
            np.concatenate([np.linspace(0.0, math.pi, 256), np.geomspace(1e-6, 0.1, 48)])
        )
        s = np.sin(0.5 * th)
        with np.errstate(divide="ignore", invalid="ignore"):
            d = np.where(th == 0, 2.0 * self.k + 1.0, np.sin((self.k + 0.5) * th) / s)
        pk = 0.5 * self.T * d
        keep = pk > 1e-14 * self.T
        self.theta, self.pk = th[keep], pk[keep]

    def A(self, theta: np.ndarray) -> np.ndarray:
        W = np.expm1(1j * theta)
        return np.exp(1j * self.k * theta) * self.plant.inverse_at_offset(W)

    def C(self, theta: np.ndarray, a: np.ndarray, n: int) -> np.ndarray:
        z = np.exp(1j * theta)
        D = (1.0 - 1.0 / z) / self.T
        return D * ((1.0 - a) * z / (z - a)) ** n


def _a(f, T):
    return np.exp(-2.0 * math.pi * np.asarray(f, dtype=float) * T)


# -- upper bounds over boxes (arrays of boxes, one filter order) ---------------------------
def _hmax_lower(n: int, a_lo: np.ndarray, a_hi: np.ndarray) -> np.ndarray:
    """Lower bound of max_j h_j(a) on [a_lo, a_hi] (log-concavity of each h_j in a)."""
    if n == 1:
        return 1.0 - a_hi  # h_0 = 1 - a, the largest term for n = 1
    # the j near each box's own modes (n - 1) a/(1 - a) at both ends: any set of j gives
    # a lower bound, the terms near the mode give the largest
    modes = np.stack([(n - 1) * a_lo / (1 - a_lo), (n - 1) * a_hi / (1 - a_hi)], axis=1)
    j = np.floor(np.minimum(modes, 1e6))[:, :, None] + np.arange(-1, 3)[None, None, :]
    j = np.maximum(j.reshape(a_lo.size, -1), 0.0)
    # log C(j + n - 1, n - 1) = sum_{i=1}^{n-1} log(j + i) - log (n - 1)!
    lc = -math.lgamma(n) + sum(np.log(j + i) for i in range(1, n))
    with np.errstate(divide="ignore", invalid="ignore"):
        h_lo = np.exp(lc + n * np.log1p(-a_lo)[:, None] + j * np.log(a_lo)[:, None])
        h_hi = np.exp(lc + n * np.log1p(-a_hi)[:, None] + j * np.log(a_hi)[:, None])
    h = np.where(np.isfinite(h_lo) & np.isfinite(h_hi), np.minimum(h_lo, h_hi), 0.0)
    return np.max(h, axis=1)


def _quant_upper(dev: _Dev, quant: int, conv: str, n, Blo, alo, ahi) -> np.ndarray:
    if quant == 4 or dev.delta == 0.0:
        return np.full(Blo.size, np.inf)
    if quant == 1:
        h = _hmax_lower(n, alo, ahi)
        return dev.c / dev.delta - Blo * 2.0 * h / dev.T
    frac, use_abs = baf_factor(conv)
    if not (use_abs or dev.k % 2 == 0):
        return np.full(Blo.size, np.inf)
    budget = dev.c if quant == 2 else dev.c + dev.b * dev.delta / dev.T
    t = (1.0 - ahi) / (1.0 + ahi)
    return budget / (frac * dev.delta * dev.att) - Blo * 2.0 / dev.T * t**n


def _pi_B(dev: _Dev, theta: np.ndarray, a: np.ndarray, n: int) -> np.ndarray:
    hn = ((1.0 - a) / (1.0 - a * np.exp(-1j * theta))) ** n
    return -np.real(np.exp(-1j * (dev.k + 1) * theta) * hn)


def _passive_upper(dev: _Dev, n, Blo, Bhi, alo, ahi, extra_theta) -> np.ndarray:
    """Upper bound of the passive K range over each box (fact 2)."""
    th = np.concatenate([np.broadcast_to(dev.theta, (Blo.size, dev.theta.size)), extra_theta], 1)
    pk = np.concatenate(
        [np.broadcast_to(dev.pk, (Blo.size, dev.pk.size)), _pk(dev, extra_theta)], axis=1
    )
    ac, ha = (0.5 * (alo + ahi))[:, None], (0.5 * (ahi - alo))[:, None]
    cos = np.cos(th)
    astar = np.clip(cos, alo[:, None], ahi[:, None])
    dmin = np.sqrt(np.maximum(1.0 - 2.0 * astar * cos + astar * astar, 0.0))
    Hs = (1.0 - alo[:, None]) / dmin
    dHda = 2.0 * np.sin(0.5 * th) / dmin**2
    rad = n * Hs ** (n - 1) * dHda * ha
    low = _pi_B(dev, th, ac, n) - rad * (1 + _INFLATE)
    Bsel = np.where(low >= 0, Blo[:, None], Bhi[:, None])
    with np.errstate(invalid="ignore", divide="ignore"):
        bound = np.where(pk > 1e-14 * dev.T, (dev.b - Bsel * low) / pk, np.inf)
    return np.min(bound, axis=1) * (1 + _INFLATE)


def _pk(dev: _Dev, th: np.ndarray) -> np.ndarray:
    s = np.sin(0.5 * th)
    with np.errstate(divide="ignore", invalid="ignore"):
        d = np.where(th == 0, 2.0 * dev.k + 1.0, np.sin((dev.k + 0.5) * th) / s)
    return 0.5 * dev.T * d


def _arc_bounds(dev: _Dev, n, tc, dth, alo, ahi):
    """Bounds of |A|, |dA/dtheta|, |C|, |dC/dtheta|, |dC/da| for |theta - tc| <= dth, a in box.

    Centre values plus Lipschitz terms (|e^{j theta} - e^{j tc}| <= |theta - tc|), so
    they tend to the centre's own values as the arc and the box shrink.
    """
    zc = np.exp(1j * tc)
    Wc = zc - 1.0
    w_s = np.abs(Wc) + dth
    if dev.rigid:
        A_s, dA_s = _rigid_arc_A(dev, Wc, w_s, dth)
    else:
        A_s, dA_s = _factored_arc_A(dev, Wc, dth)
    ac, ha = 0.5 * (alo + ahi), 0.5 * (ahi - alo)
    dm = np.abs(zc - ac) - dth - ha
    dm = np.where(dm > 0, dm, np.nan)
    Hs = (1.0 - alo) / dm
    dHdth = (1.0 - alo) * ahi / dm**2
    dHda = w_s / dm**2
    D_s = w_s / dev.T
    C_s = D_s * Hs**n
    dC_th = Hs**n / dev.T + D_s * n * Hs ** (n - 1) * dHdth
    dC_a = D_s * n * Hs ** (n - 1) * dHda
    return A_s, dA_s, C_s, dC_th, dC_a


def _rigid_arc_A(dev: _Dev, Wc, w_s, dth):
    """(|A| bound, |dA/dtheta| bound) on the arc, rigid G = (b1 W + g0)/(W^2 - tr W + det)."""
    p = dev.plant
    tr, det = p.trace_E, p.det_E
    dd = 2.0 * w_s + abs(tr)
    den_s = np.abs(Wc * Wc - tr * Wc + det) + dd * dth
    nm = np.abs(p.b1 * Wc + p.g0) - abs(p.b1) * dth
    nm = np.where(nm > 0, nm, np.nan)
    A_s = den_s / nm
    dA_s = dev.k * A_s + dd / nm + den_s * abs(p.b1) / nm**2
    return A_s, dA_s


def _factored_arc_A(dev: _Dev, Wc, dth):
    """(|A| bound, |dA/dtheta| bound) on the arc from the factored G(z) (any plant).

    A = z^k N/D with N = prod(W - p_j), D = gain prod(W - z_i), |dW/dtheta| = 1:
    |A| <= prod(|W_c - p| + dth) / (gain prod(|W_c - z| - dth)) and
    |dA/dtheta| <= k |A| + |N'|/|D| + |A| sum 1/|W - z|, |N'| <= sum_j prod_{i != j};
    nan (no bound) where the arc comes within dth of a zero.
    """
    p = dev.plant
    shape = np.shape(Wc)
    pole_up = [np.abs(Wc - q) + dth for q in p.pole_offsets]
    N_s = np.ones(shape)
    dN_s = np.zeros(shape)
    for u in pole_up:
        dN_s = dN_s * u + N_s  # (prod so far)' with one more factor
        N_s = N_s * u
    D_lo = np.full(shape, abs(p.gain))
    rD = np.zeros(shape)
    for q in p.zero_offsets:
        lo = np.abs(Wc - q) - dth
        lo = np.where(lo > 0, lo, np.nan)
        D_lo = D_lo * lo
        rD = rD + 1.0 / lo
    A_s = N_s / D_lo
    dA_s = dev.k * A_s + dN_s / D_lo + A_s * rD
    return A_s, dA_s


def _grid_crossing_upper(dev: _Dev, n, Blo, Bhi, alo, ahi) -> np.ndarray:
    """Smallest certified positive crossing K on the fixed arcs of ``_CERT_EDGES`` (fact 3)."""
    e = _CERT_EDGES[None, :]
    Bc, hB = (0.5 * (Blo + Bhi))[:, None], (0.5 * (Bhi - Blo))[:, None]
    ac, ha = (0.5 * (alo + ahi))[:, None], (0.5 * (ahi - alo))[:, None]
    a_lo, a_hi = alo[:, None], ahi[:, None]
    zero = np.zeros_like(e)
    _A, _dA, _C, _dCt, dCa_e = _arc_bounds(dev, n, e, zero, a_lo, a_hi)
    Ce = dev.C(e, ac, n)
    imF = -np.imag(dev.A(e) + Bc * Ce)
    rad = (hB * np.abs(Ce.imag) + Bhi[:, None] * dCa_e * ha) * (1 + _INFLATE)
    sure = (np.abs(imF) > rad) & np.isfinite(rad)
    sgn = np.sign(imF)
    cross = sure[:, :-1] & sure[:, 1:] & (sgn[:, :-1] != sgn[:, 1:])
    tc = 0.5 * (e[:, :-1] + e[:, 1:])
    dth = 0.5 * (e[:, 1:] - e[:, :-1])
    _A, dA_s, _C, dC_th, dC_a = _arc_bounds(dev, n, tc, dth, a_lo, a_hi)
    Cc = dev.C(tc, ac, n)
    Fc = -(dev.A(tc) + Bc * Cc)
    r = dA_s * dth + hB * np.abs(Cc.real) + Bhi[:, None] * (dC_th * dth + dC_a * ha)
    r = r * (1 + _INFLATE) + 1e-12 * np.abs(Fc)
    cand = np.where(cross & (Fc.real - r > 0) & np.isfinite(r), Fc.real + r, np.inf)
    return np.min(cand, axis=1)


def _stab_upper(dev: _Dev, n, Blo, Bhi, alo, ahi, theta_c) -> np.ndarray:
    """Upper bound of the uncoupled K_max over each box (fact 3); compiled when available."""
    from .batch import _kernel

    kern = _kernel() if USE_KERNEL else None
    if kern is None or not hasattr(kern, "stability_upper_bounds"):
        return _stab_upper_py(dev, n, Blo, Bhi, alo, ahi, theta_c)
    p = dev.plant
    args = (np.asarray(x, dtype=float) for x in (Blo, Bhi, alo, ahi, theta_c))
    return kern.stability_upper_bounds(
        dev.T, p.b1, p.g0, p.trace_E, p.det_E, dev.k, n, *args, _CERT_EDGES, **_factored(dev)
    )


def _factored(dev: _Dev) -> dict:
    """The factored G(z) for the compiled box bounds of a plant with elements ({} rigid)."""
    if dev.rigid:
        return {}
    p = dev.plant
    return dict(
        gain=p.gain,
        zero_offsets=[complex(z) for z in p.zero_offsets],
        pole_offsets=[complex(q) for q in p.pole_offsets],
    )


def _stab_upper_py(dev: _Dev, n, Blo, Bhi, alo, ahi, theta_c) -> np.ndarray:
    """Upper bound of the uncoupled K_max over each box (fact 3): the Python reference."""
    M = Blo.size
    Bc, hB = 0.5 * (Blo + Bhi), 0.5 * (Bhi - Blo)
    ac, ha = 0.5 * (alo + ahi), 0.5 * (ahi - alo)
    out = np.full(M, np.inf)
    # the crossing at z = -1 (monotone in B and in a)
    Api = float(np.real(dev.A(np.array(math.pi))))
    Cpi = lambda a: 2.0 / dev.T * ((1.0 - a) / (1.0 + a)) ** n  # noqa: E731
    kpi_hi = -(Api + Blo * Cpi(ahi))
    kpi_lo = -(Api + Bhi * Cpi(alo))
    out = np.where(kpi_lo > 0, kpi_hi * (1 + _INFLATE), out)
    out = np.minimum(out, _grid_crossing_upper(dev, n, Blo, Bhi, alo, ahi))
    ok = np.isfinite(theta_c) & (theta_c > 0) & (theta_c < math.pi)
    if not np.any(ok):
        return out
    idx = np.flatnonzero(ok)
    tc = theta_c[idx][:, None]
    # brackets around the centre's crossing: symmetric ones that shrink with the box,
    # and wide asymmetric ones for crossings where Im F is flat (near-tangent loci)
    sym = 2.0 ** -np.arange(2, 30, 2.0)
    w1 = np.concatenate([sym, np.repeat([0.75, 0.5, 0.25], 4)])[None, :]
    w2 = np.concatenate([sym, np.tile([2.0, 1.0, 0.5, 0.25], 3)])[None, :]
    t1 = np.maximum(tc * (1 - w1), 1e-12)
    t2 = np.minimum(tc * (1 + w2), math.pi - 1e-12)
    tm, dth = 0.5 * (t1 + t2), 0.5 * (t2 - t1)
    A_s, dA_s, C_s, dC_th, dC_a = _arc_bounds(dev, n, tm, dth, alo[idx][:, None], ahi[idx][:, None])
    b_c, b_h = Bc[idx][:, None], hB[idx][:, None]
    a_c, a_h = ac[idx][:, None], ha[idx][:, None]

    def imF(t):
        return -np.imag(dev.A(t) + b_c * dev.C(t, a_c, n))

    b_top = b_c + b_h
    a_lo_i, a_hi_i = alo[idx][:, None], ahi[idx][:, None]
    dCa1 = _arc_bounds(dev, n, t1, np.zeros_like(t1), a_lo_i, a_hi_i)[4]
    dCa2 = _arc_bounds(dev, n, t2, np.zeros_like(t2), a_lo_i, a_hi_i)[4]
    fixed1 = (b_h * np.abs(dev.C(t1, a_c, n).imag) + b_top * dCa1 * a_h) * (1 + _INFLATE)
    fixed2 = (b_h * np.abs(dev.C(t2, a_c, n).imag) + b_top * dCa2 * a_h) * (1 + _INFLATE)
    i1, i2 = imF(t1), imF(t2)
    certain = (np.abs(i1) > fixed1) & (np.abs(i2) > fixed2) & (np.sign(i1) != np.sign(i2))
    # K at the crossing: the bracket is cut into sub-arcs, K lies in the union of
    # their disks (centre value plus Lipschitz radius)
    S = _SUB_ARCS
    frac = (np.arange(S) + 0.5) / S
    ts = t1[..., None] + (t2 - t1)[..., None] * frac  # (M, brackets, S)
    ds = ((t2 - t1) / (2 * S))[..., None] * np.ones(S)
    lo3, hi3 = alo[idx][:, None, None], ahi[idx][:, None, None]
    _A, dA_s, _C, dC_th, dC_a = _arc_bounds(dev, n, ts, ds, lo3, hi3)
    b3, bh3, bt3, ah3 = b_c[..., None], b_h[..., None], b_top[..., None], a_h[..., None]
    Cs = dev.C(ts, a_c[..., None], n)
    Fs = -(dev.A(ts) + b3 * Cs)
    rs = (dA_s * ds + bh3 * np.abs(Cs.real) + bt3 * (dC_th * ds + dC_a * ah3)) * (1 + _INFLATE)
    rs = rs + 1e-12 * np.abs(Fs)
    lo = np.min(Fs.real - rs, axis=2)
    hi = np.max(Fs.real + rs, axis=2)
    certain &= np.all(np.isfinite(rs), axis=2)
    cand = np.where(certain & (lo > 0), hi, np.inf)
    out[idx] = np.minimum(out[idx], np.min(cand, axis=1))
    return out


_THETA_MIN = 1e-7
_CERT_EDGES = np.unique(
    np.concatenate([np.geomspace(_THETA_MIN, 0.1, 121), np.linspace(0.1, math.pi, 300)])
)


def _crossing_free_above(dev: _Dev, n, Blo, Bhi, alo, ahi, U: float) -> float:
    """A level L such that no crossing K lies in (L, U] anywhere in the box (inf if none found).

    theta in (0, pi] is cut into arcs; on each, F lies in a disk (centre value plus
    the Lipschitz radius of :func:`_arc_bounds`). An arc whose disk misses the real
    axis, or lies right of U, holds no crossing in (L, U]; the others hold crossings
    of K at most Re F + r, so L is the largest of those (arcs that set L above 0.9 U
    are cut in eight, up to four times). Below theta_min, |F| <= |A| + B |C| bounds
    the crossing K; the z = -1 crossing K_pi is monotone in B and a.
    """
    Bc, hB = 0.5 * (Blo + Bhi), 0.5 * (Bhi - Blo)
    ac, ha = 0.5 * (alo + ahi), 0.5 * (ahi - alo)
    Api = float(np.real(dev.A(np.array(math.pi))))
    cpi_lo, cpi_hi = (2.0 / dev.T * ((1.0 - x) / (1.0 + x)) ** n for x in (ahi, alo))
    kpi_lo, kpi_hi = -(Api + Bhi * cpi_hi), -(Api + Blo * cpi_lo)
    level_L = 0.0
    if kpi_lo <= U:
        level_L = max(level_L, kpi_hi * (1 + _INFLATE))
    t0 = np.array(0.5 * _THETA_MIN)
    A0, _dA, C0, _dc, _da = _arc_bounds(dev, n, t0, t0, alo, ahi)
    level_L = max(level_L, float((A0 + Bhi * C0) * (1 + _INFLATE)))
    if not level_L < U:
        return math.inf
    lo, hi = _CERT_EDGES[:-1], _CERT_EDGES[1:]
    for level in range(5):
        tc, dth = 0.5 * (lo + hi), 0.5 * (hi - lo)
        A_s, dA_s, C_s, dC_th, dC_a = _arc_bounds(dev, n, tc, dth, alo, ahi)
        Fc = -(dev.A(tc) + Bc * dev.C(tc, ac, n))
        r_box = (hB * C_s + Bc * dC_a * ha) * (1 + _INFLATE)
        r = (dA_s + Bc * dC_th) * dth * (1 + _INFLATE) + r_box
        r = r + 1e-12 * np.abs(Fc)
        if not np.all(np.isfinite(r)):
            return math.inf
        hit = (np.abs(Fc.imag) <= r) & (Fc.real - r <= U)
        top = np.where(hit, Fc.real + r, 0.0)
        block = top >= 0.9 * U
        if not np.any(block):
            return max(level_L, float(np.max(top, initial=0.0)))
        # cutting an arc shrinks only the theta part of r: when the box part alone
        # keeps the disk on the real axis near U, only a smaller box can help
        stuck = block & (np.abs(Fc.imag) <= 2.0 * r_box) & (Fc.real + r_box >= 0.9 * U)
        if np.any(stuck) or level == 4 or np.count_nonzero(block) > 2000:
            return math.inf if np.max(top) >= U else max(level_L, float(np.max(top)))
        keep_lo, keep_hi = lo[hit & ~block], hi[hit & ~block]
        level_L = max(level_L, float(np.max(top[hit & ~block], initial=0.0)))
        bad_lo, bad_hi = lo[block], hi[block]
        cuts = bad_lo[:, None] + (bad_hi - bad_lo)[:, None] * np.linspace(0, 1, 9)[None, :]
        lo, hi = cuts[:, :-1].ravel(), cuts[:, 1:].ravel()
        del keep_lo, keep_hi
    return math.inf


# -- values at box centres ------------------------------------------------------------------
def _passive_hi_many(dev: _Dev, B, a, n) -> tuple[np.ndarray, np.ndarray]:
    """min_theta (b - B pi_B)/pi_K per point, refined by parabolic steps; (value, theta*).

    Compiled (``_core.passive_k_highs``) when available; :func:`_passive_hi_many_py`
    is the reference.
    """
    from .batch import _kernel

    kern = _kernel() if USE_KERNEL else None
    if kern is None or not hasattr(kern, "passive_k_highs"):
        return _passive_hi_many_py(dev, B, a, n)
    B, a = np.asarray(B, dtype=float), np.asarray(a, dtype=float)
    return kern.passive_k_highs(dev.T, dev.k, n, dev.b, dev.theta, dev.pk, B, a)


def _passive_hi_many_py(dev: _Dev, B, a, n) -> tuple[np.ndarray, np.ndarray]:
    """min_theta (b - B pi_B)/pi_K per point, refined by parabolic steps; (value, theta*)."""
    th = dev.theta[None, :]
    vals = (dev.b - B[:, None] * _pi_B(dev, th, a[:, None], n)) / dev.pk[None, :]
    i = np.argmin(vals, axis=1)
    G = dev.theta.size
    j = np.clip(i, 1, G - 2)
    x0, x1, x2 = dev.theta[j - 1], dev.theta[j], dev.theta[j + 1]
    rows = np.arange(B.size)
    f0, f1, f2 = vals[rows, j - 1], vals[rows, j], vals[rows, j + 1]

    def f(t):
        pk = _pk(dev, t)
        return (dev.b - B * _pi_B(dev, t, a, n)) / pk

    for _ in range(10):
        d0, d2 = x1 - x0, x1 - x2
        num = d0 * d0 * (f1 - f2) - d2 * d2 * (f1 - f0)
        den = d0 * (f1 - f2) - d2 * (f1 - f0)
        with np.errstate(divide="ignore", invalid="ignore"):
            u = x1 - 0.5 * num / den
        bad = ~np.isfinite(u) | (u <= x0) | (u >= x2) | (u == x1)
        u = np.where(bad, np.where(x2 - x1 > x1 - x0, 0.5 * (x1 + x2), 0.5 * (x0 + x1)), u)
        fu = f(u)
        left, down = u < x1, fu <= f1
        nx0 = np.where(left, np.where(down, x0, u), np.where(down, x1, x0))
        nx2 = np.where(left, np.where(down, x1, x2), np.where(down, x2, u))
        nf0 = np.where(left, np.where(down, f0, fu), np.where(down, f1, f0))
        nf2 = np.where(left, np.where(down, f1, f2), np.where(down, f2, fu))
        x1, f1 = np.where(down, u, x1), np.where(down, fu, f1)
        x0, x2, f0, f2 = nx0, nx2, nf0, nf2
    best = np.minimum(vals[rows, i], f1)
    arg = np.where(f1 <= vals[rows, i], x1, dev.theta[i])
    return best, arg


def _centre_values(dev: _Dev, region: str, n: int, Bc, fc):
    """(feasible K estimate, uncoupled K_max, theta*, passive-theta*) at box centres."""
    from .batch import _damper_parts, uncoupled_k_max_many

    stab, quant, conv = parse_region(region)
    if stab == "A" and dev.rigid:
        # A lies inside the passive set, which lies inside the stable one: the
        # passive range bounds it and K_max is not needed (the final point is
        # re-checked by the exact per-point path). With plant elements (13) no longer
        # implies stability (an amplifier lag is outside it), so K_max is computed.
        ks, theta = np.full(Bc.size, np.inf), np.full(Bc.size, np.nan)
    else:
        ks, w, w1 = uncoupled_k_max_many(
            dev.model, Bc, fc, n, verify=False, with_first_crossing=True
        )
        # the crossing that bounds K_max, or (K_max = 0) the smallest positive one
        theta = np.where(np.isfinite(w), w, w1) * dev.T
    a = _a(fc, dev.T)
    p_hi, p_arg = _passive_hi_many(dev, Bc, a, n)
    g0, s1, dbaf = _damper_parts(fc, n, dev.T)
    c, d, T, b = dev.c, dev.delta, dev.T, dev.b
    frac, use_abs = baf_factor(conv)
    if d == 0.0:
        q1lo, q1hi = np.zeros(Bc.size), np.full(Bc.size, np.inf)
        q2hi = q3hi = q1hi
    else:
        q1lo = np.maximum(-c / d + Bc * s1 - Bc * g0, 0.0)
        q1hi = c / d - Bc * s1 - Bc * g0
        if use_abs or dev.k % 2 == 0:
            q2hi = c / (frac * d * dev.att) - Bc * dbaf
            q3hi = (c + b * d / T) / (frac * d * dev.att) - Bc * dbaf
        else:
            q2hi = q3hi = np.full(Bc.size, np.inf)
    upper = {1: q1hi, 2: q2hi, 3: q3hi, 4: np.full(Bc.size, np.inf)}[quant]
    lower = {1: q1lo, 2: q1hi, 3: q2hi, 4: q3hi}[quant]
    if stab == "A":
        cand = np.minimum(np.minimum(p_hi, ks), upper)
        feasible = cand > lower
    else:
        cand = np.minimum(ks, upper)
        feasible = (cand > lower) & (p_hi < cand * (1 - 1e-9))
    return np.where(feasible & np.isfinite(cand), cand, 0.0), ks, theta, p_arg


def _upper(
    dev: _Dev, region: str, n: int, Blo, Bhi, flo, fhi, theta_c, p_arg, ks_c=None, U=0.0
) -> np.ndarray:
    Bc_c, fc_c = 0.5 * (Blo + Bhi), np.sqrt(flo * fhi)
    stab, quant, conv = parse_region(region)
    alo, ahi = _a(fhi, dev.T), _a(flo, dev.T)
    ub = _quant_upper(dev, quant, conv, n, Blo, alo, ahi) * (1 + _INFLATE)
    if stab == "A":
        ub = np.minimum(ub, _passive_upper(dev, n, Blo, Bhi, alo, ahi, p_arg[:, None]))
        if not dev.rigid:
            # A lies inside the stable set too; with elements stability can bind first
            ub = np.minimum(ub, _stab_upper(dev, n, Blo, Bhi, alo, ahi, theta_c))
    else:
        ub = np.minimum(ub, _stab_upper(dev, n, Blo, Bhi, alo, ahi, theta_c))
        # boxes whose centre's K_max is far below U: if no crossing K lies in (L, U]
        # anywhere in the box and the centre is unstable at (L + U)/2, every point of
        # the box is unstable on (L, U] (stability changes only at crossings), so
        # K_max <= L on the whole box
        # boxes whose centre's K_max is far below U: if no crossing K lies in (L, U]
        # anywhere in the box, each point's stability is the same at every K in
        # (L, U] and the same across the box (a change needs a crossing); so if the
        # centre is unstable at (L + U)/2, K_max <= L on the whole box. L comes from
        # the arcs' disks (it sits above low-K crossings such as stable islands of a
        # heavily filtered damper at a low cut-off)
        low = np.flatnonzero((ks_c < 0.8 * U) & (ub > U)) if ks_c is not None else []
        levels = _crossing_levels(dev, n, Blo[low], Bhi[low], alo[low], ahi[low], U)
        cut = levels < U
        low, levels = low[cut], levels[cut]
        unstable = _unstable_many(dev, n, Bc_c[low], fc_c[low], 0.5 * (levels + U))
        ub[low] = np.where(unstable, np.minimum(ub[low], np.maximum(levels, ks_c[low])), ub[low])
    return ub


#: Set False to run the Python reference of the crossing levels instead of _core's.
USE_KERNEL = True


def _crossing_levels(dev: _Dev, n: int, Blo, Bhi, alo, ahi, U: float) -> np.ndarray:
    """:func:`_crossing_free_above` per box, by the compiled kernel when _core has it."""
    from .batch import _kernel

    kern = _kernel() if USE_KERNEL else None
    if kern is None or not hasattr(kern, "crossing_free_levels"):
        return np.array(
            [_crossing_free_above(dev, n, *x, U) for x in zip(Blo, Bhi, alo, ahi, strict=True)]
        )
    p = dev.plant
    return kern.crossing_free_levels(
        dev.T,
        p.b1,
        p.g0,
        p.trace_E,
        p.det_E,
        dev.k,
        n,
        Blo,
        Bhi,
        alo,
        ahi,
        U,
        _CERT_EDGES,
        **_factored(dev),
    )


def _unstable_at(dev: _Dev, n: int, B: float, f0: float, K: float) -> bool:
    from .stability import _loop

    return not _loop(dev.model, B, f0, n).stable(K)


def _unstable_many(dev: _Dev, n: int, B, f0, K) -> np.ndarray:
    """Loop unstable at K [N/m] at each (B, f0): the compiled Routh/eigenvalue check,
    the per-point poles where it cannot decide (or without the kernel)."""
    from .batch import _kernel, plant_factors

    B, f0, K = (np.asarray(x, dtype=float) for x in (B, f0, K))
    kern = _kernel() if USE_KERNEL else None
    fac = plant_factors(dev.plant)
    if kern is None or fac is None or B.size == 0:
        return np.array([_unstable_at(dev, n, *x) for x in zip(B, f0, K, strict=True)], bool)
    oma = -np.expm1(-2.0 * math.pi * f0 * dev.T)
    *_r, st, dec = kern.uncoupled_boundaries(
        dev.T, *fac, dev.k, n, B, oma, K, polish_steps=0, verify=False
    )
    out = ~st
    for i in np.flatnonzero(~dec):
        out[i] = _unstable_at(dev, n, B[i], f0[i], K[i])
    return out


def _polish(dev: _Dev, region: str, best, B_range, f_range, boxes) -> tuple:
    """Pattern search of centre values around the incumbent (raises the lower bound only)."""
    K, B, f0, n = best
    if not (K > 0 and math.isfinite(B) and math.isfinite(f0)):
        return best
    bx = boxes.get(n)
    hB = float(np.max(bx[:, 1] - bx[:, 0])) if bx is not None and bx.size else 0.05 * B_range[1]
    hL = float(np.max(bx[:, 3] - bx[:, 2])) if bx is not None and bx.size else 0.05
    step = np.linspace(-1.0, 1.0, 9)
    for _ in range(6):
        BB = np.clip(B + hB * step[:, None] + 0 * step[None, :], *B_range).ravel()
        FF = np.clip(f0 * np.exp(hL * step[None, :] + 0 * step[:, None]), *f_range).ravel()
        lb = _centre_values(dev, region, n, BB, FF)[0]
        i = int(np.argmax(lb))
        if lb[i] > K:
            K, B, f0 = float(lb[i]), float(BB[i]), float(FF[i])
        else:
            hB, hL = 0.25 * hB, 0.25 * hL
    return (K, B, f0, n)


# -- branch and bound -----------------------------------------------------------------------
def certified_optimum(
    model,
    region: str,
    orders,
    B_range: tuple[float, float],
    f0_range: tuple[float, float],
    *,
    rel_tol: float = 1e-3,
    max_boxes: int = 20000,
    seed: tuple[float, float, float, int] | None = None,
) -> CertifiedOptimum:
    """Largest K of ``region`` over the box, with the relative gap proven by the bounds.

    Parameters
    ----------
    model : hapticrig.DeviceModel
    region : str
        A* or B* region (e.g. "A1", "B1", "B2", "B2-eq52").
    orders : sequence of int
        Filter orders (>= 1).
    B_range : (float, float)
        Damping range [Ns/m], lower end >= 0.
    f0_range : (float, float)
        Cut-off range [Hz], positive.
    rel_tol : float
        Stop when no box can beat the best by more than this fraction.
    max_boxes : int
        Cap on evaluated boxes; the gap reached is returned if it is hit.
    seed : (K, B, f0, n), optional
        A known feasible point (the grid optimum), so the result is never below it.
    """
    stab, _q, _c = parse_region(region)
    if stab == "C":
        raise ValueError(f"region {region}: the certified search covers the A and B regions")
    blo, bhi = (float(x) for x in B_range)
    flo, fhi = (float(x) for x in f0_range)
    if not (0.0 <= blo < bhi) or not (0.0 < flo < fhi):
        raise ValueError(
            f"the certified search needs 0 <= B_lo < B_hi and 0 < f_lo < f_hi, got "
            f"B_range={B_range} Ns/m, f0_range={f0_range} Hz"
        )
    if not rel_tol > 0:
        raise ValueError(f"rel_tol must be positive, got {rel_tol}")
    dev = _Dev(model)
    best = (0.0, math.nan, math.nan, 0) if seed is None else seed
    boxes: dict[int, np.ndarray] = {}  # n -> (M, 5): Blo, Bhi, lflo, lfhi, ub
    evaluated = 0

    def evaluate(n: int, bx: np.ndarray) -> np.ndarray:
        nonlocal best, evaluated
        Bc = 0.5 * (bx[:, 0] + bx[:, 1])
        fc = np.exp(0.5 * (bx[:, 2] + bx[:, 3]))
        lb, ks, theta, p_arg = _centre_values(dev, region, n, Bc, fc)
        evaluated += bx.shape[0]
        i = int(np.argmax(lb))
        if lb[i] > best[0]:
            best = (float(lb[i]), float(Bc[i]), float(fc[i]), n)
        ub = _upper(dev, region, n, bx[:, 0], bx[:, 1], np.exp(bx[:, 2]), np.exp(bx[:, 3]),
                    theta, p_arg, ks, best[0] * (1 + rel_tol))  # fmt: skip
        return np.column_stack([bx[:, :4], np.maximum(ub, lb), lb])

    eb = np.linspace(blo, bhi, _N_INIT_B + 1)
    ef = np.linspace(math.log(flo), math.log(fhi), _N_INIT_F + 1)
    init = np.array(
        [(eb[i], eb[i + 1], ef[j], ef[j + 1]) for i in range(_N_INIT_B) for j in range(_N_INIT_F)]
    )
    for n in orders:
        boxes[int(n)] = evaluate(int(n), init)
    wB, wF = bhi - blo, math.log(fhi / flo)
    dropped = 0.0  # largest upper bound of a discarded box
    while True:
        thr = best[0] * (1 + rel_tol)
        live = {}
        for n, bx in boxes.items():
            gone = bx[:, 4] <= thr
            if np.any(gone):
                dropped = max(dropped, float(np.max(bx[gone, 4])))
            live[n] = bx[~gone]
        boxes = live
        tops = [(bx[i, 4], bx[i, 5], n, i) for n, bx in live.items() for i in range(bx.shape[0])]
        if not tops or evaluated >= max_boxes:
            break
        # half the splits go to the largest upper bounds (to close the gap), half to
        # the largest centre values (to raise the incumbent)
        by_ub = sorted(tops, reverse=True)[: _SPLIT_BATCH // 2]
        by_lb = sorted(tops, key=lambda t: -t[1])[: _SPLIT_BATCH // 2]
        pick: dict[int, list[int]] = {}
        for _ub, _lb, n, i in by_ub + by_lb:
            if i not in pick.setdefault(n, []):
                pick[n].append(i)
        for n, rows in pick.items():
            bx = boxes[n]
            sel = bx[rows]
            split_b = (sel[:, 1] - sel[:, 0]) / wB >= (sel[:, 3] - sel[:, 2]) / wF
            mid_b = 0.5 * (sel[:, 0] + sel[:, 1])
            mid_f = 0.5 * (sel[:, 2] + sel[:, 3])
            left, right = sel[:, :4].copy(), sel[:, :4].copy()
            left[:, 1] = np.where(split_b, mid_b, left[:, 1])
            right[:, 0] = np.where(split_b, mid_b, right[:, 0])
            left[:, 3] = np.where(split_b, left[:, 3], mid_f)
            right[:, 2] = np.where(split_b, right[:, 2], mid_f)
            kids = evaluate(n, np.concatenate([left, right]))
            keep = np.ones(bx.shape[0], dtype=bool)
            keep[rows] = False
            boxes[n] = np.concatenate([bx[keep], kids])
    starts = [best] + ([seed] if seed is not None and seed[3] in boxes else [])
    polished = [_polish(dev, region, st, (blo, bhi), (flo, fhi), boxes) for st in starts]
    best = max(polished, key=lambda p: p[0])
    ub_max = max([best[0], dropped] + [float(np.max(bx[:, 4])) for bx in boxes.values() if bx.size])
    gap = ub_max / best[0] - 1.0 if best[0] > 0 else math.inf
    return CertifiedOptimum(best[0], best[1], best[2], best[3], ub_max, max(gap, 0.0), evaluated)
