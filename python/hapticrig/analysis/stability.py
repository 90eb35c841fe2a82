"""Uncoupled and coupled stability of the linear discrete model (Section IV, Eqs. 21, 22).

The closed loop of Fig. 2(c) with the spring-damper law has the characteristic
equation 1 + G(z) Q(z) = 0, which, cleared of denominators, is affine in K::

    P(z) + K R(z) = 0,
    P = den_G (z - a)^n z^(k+e) + num_G (B/T) (1-a)^n (z - 1) z^(n-1+e),
    R = num_G (z - a)^n z^e,            e = 1 if n == 0 else 0.

Both are mapped by the bilinear substitution z = (1 + s T/2)/(1 - s T/2)
(|z| < 1 <=> Re s < 0), factor by factor from the offsets of the roots from
z = 1, so the coefficients stay well scaled for fast sampling. Then

* stability at a given K is decided exactly by the roots of P~ + K R~ (all in
  the open left half plane <=> all closed-loop poles strictly inside |z| = 1);
* the K at which a pole crosses the unit circle at z = e^{j theta} solves
  Im(P~(j W) conj R~(j W)) = 0, a real polynomial in lambda = W^2 whose
  positive roots, plus theta = 0 and theta = pi, give every crossing K;
  the stable K-intervals follow from one root check per interval.

The gain margin of L(z) (Eq. 22) at K is K_max / K, with w* the phase-crossover
frequency of the crossing that bounds the stable interval containing (0, K_max).

G(z) is the model's plant with its elements (:func:`hapticrig.analysis.plant.device_plant`:
a structural mode, an amplifier lag, the human on the handle side), factored as
gain prod(W - zeros) / prod(W - poles) with np poles and np - 1 zeros; every factor
enters P~ and R~ the same way as the rigid plant's two poles and one zero, so the
boundary is exact for any order (degree np + n + k + e).
"""

from __future__ import annotations

import math
import warnings
from typing import NamedTuple

import numpy as np

from . import _validate as v
from .errors import BoundaryPrecisionError, NumericalPrecisionWarning
from .plant import DiscretePlant, HumanImpedance, plant_elements, zoh_plant
from .transfer_function import LTIQ, spring_damper_q

__all__ = [
    "CharacteristicPolynomials",
    "LawStability",
    "StabilityResult",
    "StabilityTolerances",
    "characteristic_polynomials",
    "coupled_k_max",
    "coupled_stability",
    "law_stability",
    "stable_k_intervals",
    "uncoupled_k_max",
    "uncoupled_stability",
]


class StabilityTolerances(NamedTuple):
    """Numerical settings of the exact K-boundary (all dimensionless).

    Attributes
    ----------
    real_root_rel : float
        A root lambda of the crossing polynomial counts as real when
        |Im lambda| <= real_root_rel * |lambda| (default 1e-6); spurious ones
        are rejected afterwards by the residual check.
    polish_steps : int
        Secant steps refining each crossing on the factored F(theta) (default 3;
        0 keeps the polynomial roots as they are).
    verify_rel : float
        K_max is verified by root checks at K_max (1 -/+ verify_rel) (default 1e-6).
    """

    real_root_rel: float = 1e-6
    polish_steps: int = 3
    verify_rel: float = 1e-6


DEFAULT_TOLERANCES = StabilityTolerances()

#: Largest characteristic-polynomial degree (order + n + k + e) the analysis accepts;
#: the mpmath comparisons in tests/python/analysis/test_extremes.py cover up to 46.
#: The k delay poles sit at z = 0 (s = -2/T), a k-fold root that double-precision
#: root finding scatters by ~eps^(1/k) of its size: on m = 0.25 kg, b = 0.5 Ns/m,
#: B = 0, n = 2 at T = 1e-4 and 1e-3 s the boundary agrees with mpmath to 1e-15 up
#: to degree 107 (k = 103) and at degree 109 (k = 105) the loop is wrongly found
#: unstable at every K; 100 keeps a margin below that.
MAX_DEGREE = 100


class StabilityResult(NamedTuple):
    """Stability of the loop at one K.

    Attributes
    ----------
    stable : bool
        All closed-loop poles strictly inside the unit circle.
    gain_margin : float
        K_max / K of L(z) (Eq. 20-22); inf when no crossing bounds K.
    w_star : float
        Phase-crossover frequency [rad/s] of the bounding crossing (nan if none).
    k_max : float
        Largest K [N/m] with the loop stable on all of (0, k_max); 0 if none.
    poles : numpy.ndarray
        Closed-loop poles in the z-plane at this K.
    spectral_radius : float
        max |pole|.
    intervals : tuple of (float, float)
        All stable K-intervals [N/m] with K > 0.
    """

    stable: bool
    gain_margin: float
    w_star: float
    k_max: float
    poles: np.ndarray
    spectral_radius: float
    intervals: tuple[tuple[float, float], ...]


def _scaled(d: complex, T: float) -> np.ndarray:
    """(z - (1 + d)) (1 - w) / T in s, ascending: -d/T + s (1 + d/2)."""
    return np.array([-d / T, 1.0 + d / 2.0], dtype=complex)


def _unscaled(d: complex, T: float) -> np.ndarray:
    """(z - (1 + d)) (1 - w) in s, ascending: -d + s T (2 + d)/2."""
    return np.array([-d, T * (2.0 + d) / 2.0], dtype=complex)


def _roots(c: np.ndarray) -> np.ndarray:
    """Roots of the ascending polynomial c; BoundaryPrecisionError if not computable."""
    if not np.all(np.isfinite(c)):
        raise BoundaryPrecisionError(
            "polynomial coefficients overflow double precision; the boundary cannot be computed"
        )
    try:
        return np.roots(c[::-1])
    except np.linalg.LinAlgError as exc:
        raise BoundaryPrecisionError(
            f"polynomial root finding failed in double precision ({exc})"
        ) from None


def _PAD(T: float) -> np.ndarray:
    """(1 - w) in s, ascending: 1 - s T/2 (pads a factor of lower degree)."""
    return np.array([1.0, -T / 2.0], dtype=complex)


def _balanced_prod(factors: list[np.ndarray], s0: float) -> tuple[np.ndarray, float]:
    """Product of linear factors in sigma = s/s0, each normalized; (poly, log-scale)."""
    log_scale = 0.0
    out = np.array([1.0 + 0j])
    for f in factors:
        g = np.array([f[0], f[1] * s0])
        nrm = float(np.max(np.abs(g)))
        log_scale += math.log(nrm)
        out = np.convolve(out, g / nrm)
    return out, log_scale


class _Loop:
    """K-independent parts P~(s), R~(s) of the characteristic polynomial."""

    def __init__(
        self, plant: DiscretePlant, B: float, f0: float | None, n: int, k: int, T: float
    ) -> None:
        q = spring_damper_q(0.0, B, f0, n, k, T)
        self.plant, self.q, self.T, self.k, self.n, self.B = plant, q, T, k, q.n, B
        e = 1 if q.n == 0 else 0
        da = -q.one_minus_a
        # G = gain prod(W - zeros)/prod(W - poles) with order np poles and np - 1
        # zeros. Each factor (z - c)(1 - w) with c = 1 + d is a linear polynomial
        # in s; poles and filter poles are divided by T ("scaled"), zeros are not.
        np_ = plant.order
        zs = [_unscaled(dz, T) for dz in plant.zero_offsets]
        scaled = [*plant.pole_offsets, *([da] * q.n)]
        t1 = [_scaled(d, T) for d in scaled] + [_unscaled(-1.0, T)] * (k + e)
        t2 = [*zs, _scaled(0.0, T)] + [_unscaled(-1.0, T)] * (q.n - 1 + e)
        t2 += [_PAD(T)] * (k + 1)
        r = [*zs] + [_scaled(da, T) for _ in range(q.n)]
        r += [_unscaled(-1.0, T)] * e + [_PAD(T)] * (k + 1)
        # Balance: s = s0 sigma with s0 the geometric mean of the root magnitudes of
        # the first term, and every factor normalized (log-scale tracked), so that
        # neither coefficients nor their products under- or overflow for long delays.
        mags = np.array([abs(f[0] / f[1]) if f[1] != 0 else math.inf for f in t1])
        mags = mags[np.isfinite(mags) & (mags > 0)]
        self.s0 = float(np.exp(np.mean(np.log(mags)))) if mags.size else 1.0 / T
        p1, l1 = _balanced_prod(t1, self.s0)
        p2, l2 = _balanced_prod(t2, self.s0)
        pr, lr = _balanced_prod(r, self.s0)
        c2_unit = (plant.gain / T**np_) * (q.one_minus_a / T) ** q.n
        cr = plant.gain / T**np_
        with np.errstate(over="raise", under="ignore"):
            try:
                s2 = c2_unit * math.exp(l2 - l1)
                sr = cr * math.exp(lr - l1)
            except (OverflowError, FloatingPointError):
                raise BoundaryPrecisionError(
                    f"the characteristic polynomial's terms differ by more than double "
                    f"precision can hold (T = {T:g} s, k = {k}, n = {q.n})"
                ) from None
        # P = P1 + B P2: the characteristic polynomial is affine in B as well as K.
        self.P1 = np.real(p1)
        self.P2 = np.real(s2 * p2)
        self.P = self.P1 + B * self.P2
        self.R = np.real(sr * pr)
        if not (np.all(np.isfinite(self.P)) and np.all(np.isfinite(self.R))):
            raise BoundaryPrecisionError(
                f"characteristic polynomial not representable in double precision "
                f"(T = {T:g} s, k = {k}, n = {q.n}, B = {B:g} Ns/m)"
            )
        self.N = self.P.size - 1

    # -- evaluation ---------------------------------------------------------------
    def F(self, theta: np.ndarray) -> np.ndarray:
        """K at which z = e^{j theta} is a closed-loop pole: -(z^k / G + B D H^n)."""
        theta = np.asarray(theta, dtype=float)
        W = np.expm1(1j * theta)
        zk = np.exp(1j * self.k * theta)
        damper = self.q.at_theta(theta) * zk  # B D H^n with K = 0, undelayed
        return -(zk * self.plant.inverse_at_offset(W) + damper)

    def poles_s(self, K: float) -> np.ndarray:
        c = self.P + K * self.R
        nz = np.flatnonzero(c)
        if nz.size == 0:
            raise BoundaryPrecisionError(f"characteristic polynomial vanishes at K = {K}")
        c = c[: nz[-1] + 1]
        return _roots(c) if c.size > 1 else np.array([], dtype=complex)

    def poles_z(self, K: float) -> np.ndarray:
        s = self.poles_s(K) * self.s0
        h = s * self.T / 2.0
        z = (1.0 + h) / (1.0 - h)
        deficit = self.N - s.size  # roots at s = infinity are z = -1
        return np.concatenate([z, -np.ones(deficit)]) if deficit else z

    def stable(self, K: float) -> bool:
        s = self.poles_s(K)
        if self.N - s.size > 0:
            return False  # a pole on z = -1
        return bool(s.size == 0 or np.max(s.real) < 0.0)

    # -- crossings ----------------------------------------------------------------
    def crossings(self, tol: StabilityTolerances) -> list[tuple[float, float]]:
        """All (K, theta) at which a closed-loop pole lies on |z| = 1, theta in [0, pi]."""
        P, R = self.P, self.R
        out: list[tuple[float, float]] = []
        if R[0] != 0.0:
            out.append((-P[0] / R[0], 0.0))
        if R[-1] != 0.0:
            out.append((-P[-1] / R[-1], math.pi))
        sgn_e = (-1.0) ** np.arange((P.size + 1) // 2)
        sgn_o = (-1.0) ** np.arange(P.size // 2)
        Pe, Po = P[0::2] * sgn_e, P[1::2] * sgn_o
        Re, Ro = R[0::2] * sgn_e, R[1::2] * sgn_o
        S = np.polynomial.polynomial.polysub(
            np.polynomial.polynomial.polymul(Po, Re), np.polynomial.polynomial.polymul(Pe, Ro)
        )
        nz = np.flatnonzero(S)
        if nz.size == 0:
            return out
        S = S[nz[0] : nz[-1] + 1]  # drop the lambda = 0 roots (handled above)
        lam = _roots(S) if S.size > 1 else np.array([])
        ok = (lam.real > 0) & (np.abs(lam.imag) <= tol.real_root_rel * np.abs(lam))
        for L in lam[ok].real:
            theta = 2.0 * math.atan(math.sqrt(L) * self.s0 * self.T / 2.0)
            theta = self._polish(theta, tol.polish_steps)
            Fv = complex(self.F(np.array(theta)))
            if abs(Fv.imag) <= 1e-6 * abs(Fv) + 1e-300:
                out.append((Fv.real, theta))
        return out

    def _polish(self, theta: float, steps: int) -> float:
        if steps <= 0 or not 0.0 < theta < math.pi:
            return theta
        x0, x1 = theta, theta * (1.0 + 1e-7)
        f0, f1 = self.F(np.array(x0)).imag, self.F(np.array(x1)).imag
        for _ in range(steps):
            if f1 == f0:
                break
            x2 = x1 - f1 * (x1 - x0) / (f1 - f0)
            if not 0.0 < x2 < math.pi or abs(x2 - theta) > 0.05 * theta + 1e-12:
                break
            x0, f0, x1 = x1, f1, x2
            f1 = self.F(np.array(x1)).imag
        return x1 if abs(f1) <= abs(self.F(np.array(theta)).imag) else theta

    def _edges(self, tol: StabilityTolerances) -> tuple[list[float], dict[float, float]]:
        cross = [(K, th) for K, th in self.crossings(tol) if K > 0.0 and math.isfinite(K)]
        cross.sort()
        ks: list[float] = []
        theta_of: dict[float, float] = {}
        for K, th in cross:
            if ks and abs(K - ks[-1]) <= 1e-12 * K:
                continue
            ks.append(K)
            theta_of[K] = th
        return [0.0, *ks, math.inf], theta_of

    @staticmethod
    def _mid(lo: float, hi: float) -> float:
        if math.isinf(hi):
            return 1.0 if lo == 0.0 else 2.0 * lo
        return 0.5 * (lo + hi)

    def intervals(self, tol: StabilityTolerances) -> tuple[list[tuple[float, float]], dict]:
        """All stable K-intervals (K > 0), one root check per crossing-free interval."""
        edges, theta_of = self._edges(tol)
        result: list[tuple[float, float]] = []
        for lo, hi in zip(edges[:-1], edges[1:], strict=True):
            if self.stable(self._mid(lo, hi)):
                if result and result[-1][1] == lo:
                    result[-1] = (result[-1][0], hi)
                else:
                    result.append((lo, hi))
        return result, theta_of

    def first_interval(self, tol: StabilityTolerances) -> tuple[float, float]:
        """(K_max, theta*) of the stable interval starting at K = 0+, (0, nan) if none."""
        edges, theta_of = self._edges(tol)
        k_max = 0.0
        for lo, hi in zip(edges[:-1], edges[1:], strict=True):
            if not self.stable(self._mid(lo, hi)):
                break
            k_max = hi
        return k_max, theta_of.get(k_max, math.nan)


class CharacteristicPolynomials(NamedTuple):
    """P~, R~ (ascending in sigma = s/s0) and the scale s0 [rad/s].

    The closed-loop poles at stiffness K [N/m] are z = (1 + sT/2)/(1 - sT/2) with
    s = s0 sigma for the roots sigma of P~ + K R~ (plus z = -1 per degree lost).
    """

    P: np.ndarray
    R: np.ndarray
    s0: float


def characteristic_polynomials(
    model,
    B: float,
    f0: float | None,
    n: int,
    *,
    extra_damping: float = 0.0,
    human: HumanImpedance | None = None,
) -> CharacteristicPolynomials:
    """The K-affine characteristic polynomial P~ + K R~ of the loop (bilinear domain)."""
    lp = _loop(model, B, f0, n, extra_damping, human)
    return CharacteristicPolynomials(lp.P.copy(), lp.R.copy(), lp.s0)


def _loop(model, B, f0, n, extra_damping=0.0, human=None) -> _Loop:
    m, b, _c, _d, T, k = v.model_params(model)
    B = v.finite(B, "virtual damping B", "Ns/m")
    extra = v.finite(extra_damping, "extra damping", "Ns/m")
    if b + extra < 0:
        raise ValueError(f"total damping b + extra_damping must be >= 0, got {b + extra} Ns/m")
    n = v.filter_order(n)
    f0 = v.cutoff(f0, n)
    if f0 is None:
        n = 0
    elements = plant_elements(model)
    order = 2 + (2 if elements.has_mode else 0) + (1 if elements.has_amp_lag else 0)
    degree = order + n + k + (1 if n == 0 else 0)
    if degree > MAX_DEGREE:
        raise BoundaryPrecisionError(
            f"the characteristic polynomial has degree {degree} (delay k = {k} samples, "
            f"n = {n}, plant order {order}); double-precision root finding is not trusted "
            f"above degree {MAX_DEGREE}: use a longer sample period T so that td/T is smaller"
        )
    plant = zoh_plant(m, b + extra, T, human, elements)
    return _Loop(plant, B, f0, n, k, T)


def _k_max_of(loop: _Loop, tol: StabilityTolerances, verify: bool = True) -> tuple[float, float]:
    k_max, theta = loop.first_interval(tol)
    if verify and k_max > 0.0 and math.isfinite(k_max):
        _verify(loop, k_max, tol)
    return k_max, theta / loop.T


def _verify(loop: _Loop, k_max: float, tol: StabilityTolerances) -> None:
    r = tol.verify_rel
    if loop.stable(k_max * (1 - r)) and not loop.stable(k_max * (1 + r)):
        return
    r_big = 1e-3
    if loop.stable(k_max * (1 - r_big)) and not loop.stable(k_max * (1 + r_big)):
        warnings.warn(
            f"stability boundary K_max = {k_max:.10g} N/m verified only to a relative "
            f"{r_big:g} (not {r:g}) by root checks (T = {loop.T:g} s, k = {loop.k}, "
            f"n = {loop.n}, B = {loop.B:g} Ns/m); double precision is near its limit",
            NumericalPrecisionWarning,
            stacklevel=3,
        )
        return
    raise BoundaryPrecisionError(
        f"stability boundary K_max = {k_max:.10g} N/m fails its root check at "
        f"K_max (1 -/+ {r_big:g}) (T = {loop.T:g} s, k = {loop.k}, n = {loop.n}, "
        f"B = {loop.B:g} Ns/m): double precision cannot resolve this boundary"
    )


def _result(loop: _Loop, K: float, tol: StabilityTolerances) -> StabilityResult:
    K = v.finite(K, "virtual stiffness K", "N/m")
    intervals, theta_of = loop.intervals(tol)
    # the first stable interval from K = 0+ is the first of the merged intervals
    # when it starts at 0 (the same edges and root checks as first_interval)
    k_max = intervals[0][1] if intervals and intervals[0][0] == 0.0 else 0.0
    if k_max > 0.0 and math.isfinite(k_max):
        _verify(loop, k_max, tol)
    w_star = theta_of.get(k_max, math.nan) / loop.T
    poles = loop.poles_z(K)
    rho = float(np.max(np.abs(poles))) if poles.size else 0.0
    stable = loop.stable(K)
    gm = math.inf if math.isinf(k_max) else (k_max / K if K > 0 else math.inf)
    return StabilityResult(stable, gm, w_star, k_max, poles, rho, tuple(intervals))


def uncoupled_stability(
    model,
    K: float,
    B: float,
    f0: float | None,
    n: int,
    *,
    extra_damping: float = 0.0,
    tolerances: StabilityTolerances = DEFAULT_TOLERANCES,
) -> StabilityResult:
    """Uncoupled (no human) stability of the display, Inequality (21).

    Parameters
    ----------
    model : hapticrig.DeviceModel
        m [kg], b [Ns/m], T [s], td [s] (whole samples) are used.
    K : float
        Virtual stiffness [N/m].
    B : float
        Virtual damping [Ns/m].
    f0 : float or None
        Low-pass cut-off [Hz]; None or ``n == 0`` for no filter.
    n : int
        Filter order.
    extra_damping : float, optional
        Added to b [Ns/m], e.g. the Coulomb-friction describing function 4c/(pi V).
    tolerances : StabilityTolerances, optional

    Returns
    -------
    StabilityResult
    """
    return _result(_loop(model, B, f0, n, extra_damping), K, tolerances)


def uncoupled_k_max(
    model,
    B: float,
    f0: float | None,
    n: int,
    *,
    extra_damping: float = 0.0,
    tolerances: StabilityTolerances = DEFAULT_TOLERANCES,
) -> float:
    """Largest K [N/m] with the uncoupled loop stable for every K in (0, K_max).

    Returns 0.0 when the loop is unstable for small K > 0 (e.g. strongly negative
    B) and inf when no crossing bounds K. ``extra_damping`` [Ns/m] is added to b,
    so the friction-corrected boundary at velocity amplitude V is
    ``uncoupled_k_max(model, B, f0, n, extra_damping=coulomb_equivalent_damping(c, V))``.
    """
    return _k_max_of(_loop(model, B, f0, n, extra_damping), tolerances)[0]


def stable_k_intervals(
    model,
    B: float,
    f0: float | None,
    n: int,
    *,
    extra_damping: float = 0.0,
    human: HumanImpedance | None = None,
    tolerances: StabilityTolerances = DEFAULT_TOLERANCES,
) -> list[tuple[float, float]]:
    """Every K-interval [N/m] (K > 0) on which the loop is stable."""
    return _loop(model, B, f0, n, extra_damping, human).intervals(tolerances)[0]


def coupled_stability(
    model,
    K: float,
    B: float,
    f0: float | None,
    n: int,
    human: HumanImpedance,
    *,
    tolerances: StabilityTolerances = DEFAULT_TOLERANCES,
) -> StabilityResult:
    """Stability of the display coupled to the human impedance ``human`` (Fig. 10)."""
    return _result(_loop(model, B, f0, n, 0.0, human), K, tolerances)


def coupled_k_max(
    model,
    B: float,
    f0: float | None,
    n: int,
    human: HumanImpedance,
    *,
    tolerances: StabilityTolerances = DEFAULT_TOLERANCES,
) -> float:
    """Largest K [N/m] with the coupled loop stable on (0, K_max) (Fig. 10)."""
    return _k_max_of(_loop(model, B, f0, n, 0.0, human), tolerances)[0]


class LawStability(NamedTuple):
    """Stability of the loop closed by a general law Q(z).

    Attributes
    ----------
    stable : bool
    poles : numpy.ndarray
        Closed-loop poles (z-plane).
    spectral_radius : float
    gain_margin : float
        Factor by which Q can be scaled before a pole reaches |z| = 1 through a
        phase crossover of L = G Q (inf if none; evaluated on a dense grid).
    w_star : float
        Phase-crossover frequency [rad/s] (nan if none).
    """

    stable: bool
    poles: np.ndarray
    spectral_radius: float
    gain_margin: float
    w_star: float


def law_stability(
    model, q: LTIQ, human: HumanImpedance | None = None, n_grid: int = 4096
) -> LawStability:
    """Closed-loop stability of the display rendering a general causal LTI law ``q``.

    Exact pole test on den_G den_Q + num_G num_Q (z-plane); the gain margin of
    L = G Q is found on ``n_grid`` log-spaced frequencies refined by bisection.
    """
    m, b, _c, _d, T, _k = v.model_params(model)
    if abs(q.T - T) > 1e-12 * T:
        raise ValueError(f"law sample period {q.T} s differs from the model's T = {T} s")
    plant = zoh_plant(m, b, T, human, plant_elements(model))
    P = np.polynomial.polynomial
    char = P.polyadd(P.polymul(plant.den, q.den), P.polymul(plant.num, q.num))
    char = np.trim_zeros(char, "b")
    poles = np.roots(char)
    rho = float(np.max(np.abs(poles))) if poles.size else 0.0
    theta = np.concatenate(
        [np.geomspace(1e-6, 1.0, n_grid // 2), np.linspace(1.0, np.pi, n_grid // 2)]
    )
    theta = np.unique(theta)

    def L(th):
        return plant.at_offset(np.expm1(1j * th)) * q.at(np.exp(1j * th))

    vals = L(theta)
    im = vals.imag
    gm, ws = math.inf, math.nan
    for i in np.flatnonzero(np.sign(im[:-1]) * np.sign(im[1:]) < 0):
        lo, hi = theta[i], theta[i + 1]
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            if np.sign(L(mid).imag) == np.sign(L(lo).imag):
                lo = mid
            else:
                hi = mid
        val = complex(L(0.5 * (lo + hi)))
        if val.real < 0 and -1.0 / val.real < gm:
            gm, ws = -1.0 / val.real, 0.5 * (lo + hi) / T
    return LawStability(bool(rho < 1.0), poles, rho, gm, ws)
