"""Sampled-data passivity (Section IV-A, Inequalities 13, 16, 17).

Plant elements (issue 14): the condition involves only the law and the damping b
at the node where the force is applied, not the mass. With a structural mode that
node is the motor side (actuator, encoder and b there), and the mode's
spring-damper and handle mass form a passive two-port to the hand, so (13) with
the motor-side b stays sufficient for passivity at the handle (no longer
necessary). An amplifier lag between the hold and the device is not in (13): the
result is then for the rigid model only, and says so (``PassivityResult.scope``).

Colgate and Schenkel's condition for the display of Fig. 2(a) rendering Q(z)::

    b > (T/2) sup_{0 <= theta <= pi} Re{(1 - e^{-j theta}) Q(e^{j theta})} / (1 - cos theta)

with theta = w T. Eq. (13) is printed with (1 - e^{+j w T}) and an extra
e^{-j w td}; that form fails its own limiting case (17) (it gives b > KT/2 + B,
which would call every negative B passive) and counts the delay twice when Q
already contains z^-k. Here Q contains the delay z^-k and the kernel is
(1 - e^{-j theta}), which reproduces (17) b > KT/2 + |B| and the delay term
K (T/2 + td) of (16).

Using 1 - e^{-j theta} = 2j sin(theta/2) e^{-j theta/2} the integrand becomes
Pi(theta) = -(T/2) Im{e^{-j theta/2} Q(e^{j theta})} / sin(theta/2), whose
theta -> 0 limit is (T/2) (Q(1) - 2 Q'(1)) (used exactly at theta = 0).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from . import _validate as v
from ._scalar import bounded_min
from .plant import condition_notes
from .transfer_function import LTIQ, SpringDamperQ, spring_damper_q

__all__ = [
    "PassivityResult",
    "passivity_damping_coefficient",
    "passivity_function",
    "passivity_k_interval",
    "passivity_required_damping",
    "sampled_data_passive",
]

DEFAULT_N_THETA = 2048


def _theta_grid(n_theta: int) -> np.ndarray:
    n_theta = max(int(n_theta), 16)
    return np.unique(
        np.concatenate(
            [[0.0], np.geomspace(1e-6, 0.1, n_theta // 4), np.linspace(0.0, math.pi, n_theta)]
        )
    )


def passivity_function(q: LTIQ, theta: np.ndarray) -> np.ndarray:
    """Pi(theta) [Ns/m]: the right side of Inequality (13) at theta = w T (exact at 0)."""
    theta = np.asarray(theta, dtype=float)
    T = q.T
    out = np.empty(theta.shape)
    zero = theta == 0.0
    if np.any(zero):
        out[zero] = 0.5 * T * (q.dc_gain() - 2.0 * q.dc_slope())
    th = theta[~zero]
    if th.size:
        if isinstance(q, SpringDamperQ):
            qv = q.at_theta(th)
        else:
            qv = q.at(np.exp(1j * th))
        out[~zero] = -0.5 * T * np.imag(np.exp(-0.5j * th) * qv) / np.sin(0.5 * th)
    return out


def _sup(fun, n_theta: int) -> tuple[float, float]:
    grid = _theta_grid(n_theta)
    vals = fun(grid)
    best_i = int(np.argmax(vals))
    best, arg = float(vals[best_i]), float(grid[best_i])
    # refine the three largest local maxima
    interior = np.flatnonzero((vals[1:-1] >= vals[:-2]) & (vals[1:-1] >= vals[2:])) + 1
    cand = sorted(interior, key=lambda i: -vals[i])[:3]
    for i in cand:
        x, fx = bounded_min(
            lambda t: -float(fun(np.array([t]))[0]), grid[i - 1], grid[i + 1], 1e-10
        )
        if -fx > best:
            best, arg = float(-fx), float(x)
    return best, arg


class PassivityResult(NamedTuple):
    """Sampled-data passivity of a law on a device.

    Attributes
    ----------
    passive : bool
        b > required_damping (Inequality 13).
    required_damping : float
        sup_theta Pi(theta) [Ns/m].
    w_worst : float
        Frequency [rad/s] of the supremum.
    scope : str
        How (13) treats the model's plant elements: "" for the rigid plant (exact),
        else the note of :func:`hapticrig.analysis.plant.condition_notes` (sufficient
        with a mode; "rigid model only" with an amplifier lag).
    """

    passive: bool
    required_damping: float
    w_worst: float
    scope: str = ""


def passivity_required_damping(q: LTIQ, n_theta: int = DEFAULT_N_THETA) -> tuple[float, float]:
    """(sup_theta Pi(theta) [Ns/m], its frequency [rad/s]) for law ``q``."""
    best, arg = _sup(lambda th: passivity_function(q, th), n_theta)
    return best, arg / q.T


def sampled_data_passive(model, q: LTIQ, n_theta: int = DEFAULT_N_THETA) -> PassivityResult:
    """Inequality (13) for a device model and any causal law ``q`` (delay inside ``q``)."""
    b = v.non_negative(model.b, "viscous damping b", "Ns/m")
    T = v.positive(model.T, "sample period T", "s")
    if abs(q.T - T) > 1e-12 * T:
        raise ValueError(f"law sample period {q.T} s differs from the model's T = {T} s")
    need, w = passivity_required_damping(q, n_theta)
    scope = condition_notes(model).get("passivity (13)", "")
    return PassivityResult(bool(b > need), need, w, scope)


def passivity_damping_coefficient(
    T: float,
    td: float,
    f0: float | None,
    n: int,
    sign: int = 1,
    n_theta: int = DEFAULT_N_THETA,
) -> float:
    """The passivity damping coefficient g(T, td, f0, n) of Inequality (16) (Fig. 8).

    g = sup_theta Pi_B(theta) / |B| for the damping part of the law alone
    (``sign`` = +1 for positive B, -1 for negative B, where g = 1). With it,
    b > K (T/2 + td) + g |B| is sufficient for passivity and exact when the two
    suprema coincide (always for B <= 0, and for no delay and no filter, Eq. 17).

    Parameters
    ----------
    T : float
        Sample period [s].
    td : float
        Delay [s], a whole number of samples.
    f0 : float or None
        Cut-off [Hz]; None or n = 0 for no filter.
    n : int
        Filter order.
    sign : {1, -1}
        Sign of B.
    """
    T = v.positive(T, "sample period T", "s")
    k = v.delay_samples(v.non_negative(td, "delay td", "s"), T)
    if sign not in (1, -1):
        raise ValueError(f"sign must be +1 or -1, got {sign!r}")
    q = spring_damper_q(0.0, float(sign), f0, n, k, T)
    return passivity_required_damping(q, n_theta)[0]


def passivity_k_interval(
    model, B: float, f0: float | None, n: int, n_theta: int = DEFAULT_N_THETA
) -> tuple[float, float]:
    """(K_lo, K_hi) [N/m]: the sampled-data passive stiffnesses at damping B.

    Pi is affine in K, Pi = K pi_K(theta) + B pi_B(theta), so the passive set is
    the interval where K pi_K < b - B pi_B for every theta; each theta gives a
    bound, refined around the binding one. Returns (nan, nan) if empty.
    """
    _m, b, _c, _d, T, k = v.model_params(model)
    qK = spring_damper_q(1.0, 0.0, None, 0, k, T)
    qB = spring_damper_q(0.0, B, f0, n, k, T)
    grid = _theta_grid(n_theta)
    pk = passivity_function(qK, grid)
    pb = passivity_function(qB, grid)
    rhs = b - pb
    small = np.abs(pk) <= 1e-14 * T
    if np.any(small & (rhs <= 0)):
        return (math.nan, math.nan)
    pos, neg = (pk > 0) & ~small, (pk < 0) & ~small
    hi = float(np.min(rhs[pos] / pk[pos])) if np.any(pos) else math.inf
    lo = float(np.max(rhs[neg] / pk[neg])) if np.any(neg) else -math.inf

    def bound(t: float) -> float:
        tt = np.array([t])
        return float((b - passivity_function(qB, tt)[0]) / passivity_function(qK, tt)[0])

    if math.isfinite(hi):
        i = int(np.flatnonzero(pos)[np.argmin(rhs[pos] / pk[pos])])
        if 0 < i < grid.size - 1:
            hi = min(hi, float(bounded_min(bound, grid[i - 1], grid[i + 1], 1e-9)[1]))
    if math.isfinite(lo):
        i = int(np.flatnonzero(neg)[np.argmax(rhs[neg] / pk[neg])])
        if 0 < i < grid.size - 1:
            lo = max(
                lo, float(-bounded_min(lambda t: -bound(t), grid[i - 1], grid[i + 1], 1e-9)[1])
            )
    if not lo < hi:
        return (math.nan, math.nan)
    return (lo, hi)
