"""Quantization-error analysis (Section V): ||Q||_l1 (Eqs. 42-45), the back-and-forth
sum |Q|_BAF = Q(-1) (Eq. 51), the malicious-touch (52) and uncoupled (53)
limit-cycle conditions, and the describing function of the quantizer (Eq. 25).

Conventions for the back-and-forth conditions
---------------------------------------------
Eq. (52) as printed, c > |Q|_BAF Delta/2, uses the *signed* sum of Eq. (51). For
the spring-damper law with an odd delay k, Q(-1) = (-1)^k [K + (2B/T) tanh(w0 T/2)^n]
is negative, so the printed inequality holds for every K: it is vacuous. The
energy balance behind it (Eqs. 46-50) only says that the cycle gains energy when
the *magnitude* of the alternating force beats friction, so the meaningful
condition is c > |Q(-1)| Delta/2 (convention ``"abs"``, the default here).
Table I of the paper (B2 = 1892 N/m at B = 14.74 Ns/m, w0 = 503 rad/s, n = 4)
is reproduced with the stricter c > |Q(-1)| Delta (convention ``"table1"``:
the full quantization interval, as in the l1 condition (44)); ``"printed"`` keeps
the signed sum with Delta/2 for comparison.

Plant elements (issue 14)
-------------------------
The energy arguments of (44)-(53) involve only the force the law applies where the
encoder, b and c are, so they carry over to a structural mode unchanged (the
encoder, the actuator, b and c are all on the motor side; the mode's spring,
damper and handle mass are passive). An amplifier lag with impulse response
w_a e^{-w_a t} (positive, unit area) cannot raise the peak of the applied force
error, so (44)/(45) are unchanged; the alternating force of a back-and-forth
cycle, a +/-1 square wave of period 2T after the hold, reaches the device as
+/- tanh(w_a T/2), so (52)/(53) use |Q|_BAF tanh(pi amp_bw_hz T)
(:func:`baf_attenuation`, 1 without a lag). Stiction only holds the motor at
rest; the conditions use the sliding c (conservative). Encoder jitter is not
covered: the conditions assume |position error| <= Delta
(see :func:`hapticrig.analysis.plant.condition_notes`).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from . import _validate as v
from .plant import plant_elements
from .transfer_function import LTIQ, SpringDamperQ, spring_damper_q

__all__ = [
    "BAF_CONVENTIONS",
    "L1Norm",
    "LimitCyclePrediction",
    "baf_attenuation",
    "baf_factor",
    "coulomb_equivalent_damping",
    "describing_function",
    "l1_norm",
    "malicious_k_max",
    "no_malicious_limit_cycles",
    "no_uncoupled_limit_cycles",
    "predict_limit_cycle",
    "quantization_error_passive",
    "quantization_passive_k_max",
    "uncoupled_lc_k_max",
]

BAF_CONVENTIONS = ("abs", "table1", "printed")


class L1Norm(NamedTuple):
    """||Q||_l1 [N/m] with a rigorous bracket: lower <= ||Q||_l1 <= upper."""

    value: float
    lower: float
    upper: float
    n_terms: int


def l1_norm(q: LTIQ, *, rel_tol: float = 1e-12, max_terms: int = 1_000_000) -> L1Norm:
    """The l1 norm sum_k |q(k)| of a control law (Eq. 42).

    For the spring-damper law the value is exact in closed form
    (|K + B g0| + |B| sum_{j>=1} |g(j)|, see :meth:`SpringDamperQ.l1_norm`). For a
    general stable IIR law the impulse response is summed to N terms and the
    tail is bounded rigorously by Cauchy-Schwarz with weight r^-k
    (rho(A) < r < 1): sum_{k>N} |q(k)| <= sqrt(x^T W x) r^N / sqrt(1 - r^2), with
    W the observability Gramian of (A/r, C) and x = (A/r)^N B; N doubles until
    the bound is below ``rel_tol`` times the partial sum.

    Raises
    ------
    ValueError
        If the law is unstable (its l1 norm is infinite).
    """
    if isinstance(q, SpringDamperQ):
        val = q.l1_norm()
        return L1Norm(val, val, val, 0)
    if not q.is_stable():
        raise ValueError(
            f"||Q||_l1 is infinite: Q has poles {q.poles()} on or outside the unit circle"
        )
    num, den = q.num, q.den
    nd = den.size - 1
    if nd == 0:
        val = float(np.sum(np.abs(num)))
        return L1Norm(val, val, val, num.size)
    # Controllable-canonical state space of the strictly proper part, q(k) = C A^(k-1) B, k >= 1.
    nn = max(num.size, nd + 1)
    numf = np.zeros(nn)
    numf[: num.size] = num
    d0 = numf[0]
    rest = numf[1:] - d0 * np.concatenate([den[1:], np.zeros(nn - 1 - nd)])
    p = max(nd, rest.size)
    A = np.zeros((p, p))
    dd = np.zeros(p)
    dd[:nd] = den[1:]
    A[0, :] = -dd
    A[1:, :-1] = np.eye(p - 1)
    Bv = np.zeros(p)
    Bv[0] = 1.0
    C = np.zeros(p)
    C[: rest.size] = rest
    rho = float(np.max(np.abs(np.linalg.eigvals(A))))
    r = 0.5 * (1.0 + rho)
    Ar = A / r
    from scipy import linalg

    Wo = linalg.solve_discrete_lyapunov(Ar.T, np.outer(C, C))
    N = 64
    while True:
        h = q.impulse_response(N + 1)
        partial = float(np.sum(np.abs(h)))
        x = np.linalg.matrix_power(Ar, N) @ Bv
        tail = math.sqrt(max(float(x @ Wo @ x), 0.0)) * r**N / math.sqrt(1.0 - r * r)
        if tail <= rel_tol * max(partial, 1e-300) or N >= max_terms:
            return L1Norm(partial + 0.5 * tail, partial, partial + tail, N + 1)
        N *= 2


def baf_factor(convention: str) -> tuple[float, bool]:
    """(fraction of Delta, use |Q(-1)|) for a back-and-forth convention."""
    if convention == "abs":
        return 0.5, True
    if convention == "table1":
        return 1.0, True
    if convention == "printed":
        return 0.5, False
    raise ValueError(
        f"unknown back-and-forth convention {convention!r}; use one of {BAF_CONVENTIONS}"
    )


def baf_attenuation(model) -> float:
    """Factor tanh(pi amp_bw_hz T) by which an amplifier lag shrinks |Q|_BAF (1 without).

    The back-and-forth force alternates every sample; held, it is a +/-1 square
    wave of period 2T, whose steady response through the lag w_a/(s + w_a) swings
    between +/- tanh(w_a T/2). Multiplies |Q|_BAF in Inequalities (52), (53).
    """
    el = plant_elements(model)
    if not el.has_amp_lag:
        return 1.0
    T = v.positive(model.T, "sample period T", "s")
    return math.tanh(math.pi * el.amp_bw_hz * T)


def _baf_value(q: LTIQ, use_abs: bool, attenuation: float = 1.0) -> float:
    s = q.baf_sum() * attenuation
    return abs(s) if use_abs else s


def quantization_error_passive(model, q: LTIQ) -> bool:
    """Inequality (44): c > ||Q||_l1 Delta (uses the rigorous upper bound)."""
    c, delta = _c_delta(model)
    return bool(c > l1_norm(q).upper * delta)


def no_malicious_limit_cycles(model, q: LTIQ, convention: str = "abs") -> bool:
    """Inequality (52): c > |Q|_BAF Delta/2 (see the module notes on conventions).

    With an amplifier lag |Q|_BAF is multiplied by :func:`baf_attenuation`.
    """
    c, delta = _c_delta(model)
    frac, use_abs = baf_factor(convention)
    return bool(c > _baf_value(q, use_abs, baf_attenuation(model)) * frac * delta)


def no_uncoupled_limit_cycles(model, q: LTIQ, convention: str = "abs") -> bool:
    """Inequality (53): c + b Delta/T > |Q|_BAF Delta/2 (|Q|_BAF times :func:`baf_attenuation`)."""
    c, delta = _c_delta(model)
    frac, use_abs = baf_factor(convention)
    b = v.non_negative(model.b, "viscous damping b", "Ns/m")
    T = v.positive(model.T, "sample period T", "s")
    return bool(c + b * delta / T > _baf_value(q, use_abs, baf_attenuation(model)) * frac * delta)


def _c_delta(model) -> tuple[float, float]:
    return (
        v.non_negative(model.c, "Coulomb friction c", "N"),
        v.non_negative(model.delta, "quantization delta", "m"),
    )


def _template(model, B, f0, n) -> SpringDamperQ:
    _m, _b, _c, _d, T, k = v.model_params(model)
    return spring_damper_q(0.0, B, f0, n, k, T)


def quantization_passive_k_max(model, B: float, f0: float | None, n: int) -> float:
    """Largest K [N/m] satisfying (45), c > ||Q||_l1 Delta (inf when Delta = 0).

    ||Q||_l1 = |K + B g0| + |B| S1 is piecewise linear in K, so the boundary is
    K = c/Delta - B g0 - |B| S1 (returns -inf when no K >= -B g0 qualifies).
    """
    q = _template(model, B, f0, n)
    c, delta = _c_delta(model)
    if delta == 0.0:
        return math.inf
    g0, s1 = q.damper_l1_parts()
    return c / delta - q.B * g0 - abs(q.B) * s1


def _baf_k_max(model, B, f0, n, budget_N: float, convention: str) -> float:
    q = _template(model, B, f0, n)
    _c, delta = _c_delta(model)
    frac, use_abs = baf_factor(convention)
    if delta == 0.0:
        return math.inf
    bound = budget_N / (frac * delta * baf_attenuation(model))
    damp = q.B * q.damper_baf()
    if use_abs:
        return bound - damp  # |K + damp| < bound, upper end
    # signed: (-1)^k (K + damp) < bound
    return bound - damp if q.k % 2 == 0 else math.inf


def malicious_k_max(model, B: float, f0: float | None, n: int, convention: str = "abs") -> float:
    """Onset K [N/m] of malicious-touch limit cycles, Inequality (52).

    With the default ``"abs"`` convention, c > |Q(-1)| Delta/2 gives
    K < 2c/Delta - (2B/T) tanh(w0 T/2)^n. ``"printed"`` (signed Q(-1)) returns
    inf for odd delays, where (52) as printed is vacuous; ``"table1"`` uses Delta.
    """
    c, _d = _c_delta(model)
    return _baf_k_max(model, B, f0, n, c, convention)


def uncoupled_lc_k_max(model, B: float, f0: float | None, n: int, convention: str = "abs") -> float:
    """Onset K [N/m] of uncoupled limit cycles, Inequality (53): c + b Delta/T > |Q(-1)| Delta/2."""
    c, delta = _c_delta(model)
    b = v.non_negative(model.b, "viscous damping b", "Ns/m")
    T = v.positive(model.T, "sample period T", "s")
    return _baf_k_max(model, B, f0, n, c + b * delta / T, convention)


def describing_function(A: float | np.ndarray) -> np.ndarray:
    """N(A) of Eq. (25) for the kappa = 1/2 quantizer, A in quantization intervals.

    N(A) = 2/(pi A) + 4/(pi A^2) sum_{l=1}^{floor(A)} sqrt(A^2 - l^2); it is 2/(pi A)
    below one interval, has its minimum 2/pi at A = 1, and tends to 1 for large A.
    """
    arr = np.asarray(A, dtype=float)
    if np.any(~np.isfinite(arr)) or np.any(arr <= 0):
        raise ValueError(f"describing-function amplitude A must be positive and finite, got {A!r}")
    flat = arr.ravel()
    out = np.empty_like(flat)
    for i, a in enumerate(flat):
        L = np.arange(1, math.floor(a) + 1, dtype=float)
        out[i] = 2.0 / (math.pi * a) + 4.0 / (math.pi * a * a) * float(
            np.sum(np.sqrt(np.maximum(a * a - L * L, 0.0)))
        )
    return out.reshape(arr.shape) if arr.shape else out[0]


def coulomb_equivalent_damping(c: float, V: float) -> float:
    """Describing-function damping 4c/(pi V) [Ns/m] of Coulomb friction.

    Coulomb friction c [N] acting on a sinusoidal velocity of amplitude V [m/s]
    dissipates like an extra viscous damper of this size.
    """
    c = v.non_negative(c, "Coulomb friction c", "N")
    V = v.positive(V, "velocity amplitude V", "m/s")
    return 4.0 * c / (math.pi * V)


class LimitCyclePrediction(NamedTuple):
    """Describing-function prediction of a quantization limit cycle (Eqs. 26, 27).

    Attributes
    ----------
    exists : bool
        L(e^{j w* T}) N(A) = -1 has a solution with A < 1 interval (stable limit cycle).
    w_star : float
        Predicted frequency [rad/s] (the phase crossover of L).
    amplitude_intervals : float
        Predicted amplitude A [quantization intervals] on the small-amplitude branch.
    amplitude_m : float
        The same in metres (A Delta).
    gain_margin : float
        GM of L at the configuration; N(A) = GM on the limit cycle.
    all_amplitudes : tuple of float
        Every A in (0, 20] with N(A) = GM (large-amplitude ones are unstable cycles).
    """

    exists: bool
    w_star: float
    amplitude_intervals: float
    amplitude_m: float
    gain_margin: float
    all_amplitudes: tuple[float, ...]


def predict_limit_cycle(
    model, K: float, B: float, f0: float | None, n: int
) -> LimitCyclePrediction:
    """Predicted frequency and amplitude of the quantization limit cycle (no Coulomb friction).

    On the phase crossover w* of L(z), L = -1/GM, so Eq. (26) needs N(A) = GM.
    For a stable loop (GM > 1) the small-amplitude branch N = 2/(pi A) gives
    A = 2/(pi GM) < 1; friction may suppress the cycle (Inequalities 52, 53).
    """
    from .stability import uncoupled_stability

    res = uncoupled_stability(model, K, B, f0, n)
    gm, ws = res.gain_margin, res.w_star
    delta = v.non_negative(model.delta, "quantization delta", "m")
    if not (math.isfinite(gm) and math.isfinite(ws)) or not res.stable:
        return LimitCyclePrediction(False, ws, math.nan, math.nan, gm, ())
    amps: list[float] = []
    small = 2.0 / (math.pi * gm)
    if small < 1.0:
        amps.append(small)
    grid = np.linspace(1.0, 20.0, 4000)
    vals = describing_function(grid) - gm
    for i in np.flatnonzero(np.sign(vals[:-1]) * np.sign(vals[1:]) < 0):
        lo, hi = grid[i], grid[i + 1]
        for _ in range(50):
            mid = 0.5 * (lo + hi)
            if np.sign(describing_function(mid) - gm) == np.sign(vals[i]):
                lo = mid
            else:
                hi = mid
        amps.append(0.5 * (lo + hi))
    exists = small < 1.0
    return LimitCyclePrediction(
        exists,
        ws,
        small if exists else math.nan,
        small * delta if exists else math.nan,
        gm,
        tuple(amps),
    )
