"""Rendering accuracy (Section III-C, Fig. 6): the stiffness and damping the
sampled-data display actually presents at interaction frequency w.

The impedance seen from the handle, F_h / X at frequency w [rad/s], is::

    Z(w) = [-m w^2 + j b w] + Q(e^{j w T}) (1 - e^{-j w T}) / (j w T)

(the bracket is the device, dropped with ``include_device=False``; the last
factor is the zero-order hold's fundamental). K_eff = Re Z and B_eff = Im Z / w.

With plant elements (issue 14) the law's force passes through the amplifier lag
L(jw) = w_a/(jw + w_a), and a structural mode puts the motor node
S_1 = -m_1 w^2 + j b w + Q ZOH L in series with the mode's k_m + j w b_m, seen
from the handle mass m_2::

    Z(w) = -m_2 w^2 + (k_m + j w b_m) S_1 / (k_m + j w b_m + S_1)

(m_1 = (1 - r) m, m_2 = r m; without the mode Z = -m w^2 + j b w + Q ZOH L).
At low frequency the law alone gives K_eff -> K and B_eff -> B - K (T/2 + td);
with the device, K_eff crosses zero near the stiffness bandwidth sqrt(K/m), and
the damping fades beyond the filter bandwidth w0.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from . import _validate as v
from .plant import plant_elements
from .transfer_function import spring_damper_q

__all__ = ["EffectiveImpedance", "effective_impedance"]


class EffectiveImpedance(NamedTuple):
    """Effective stiffness and damping against interaction frequency.

    Attributes
    ----------
    w : numpy.ndarray
        Interaction frequencies [rad/s].
    K_eff : numpy.ndarray
        Re Z(w) [N/m].
    B_eff : numpy.ndarray
        Im Z(w) / w [Ns/m].
    stiffness_bandwidth : float
        sqrt(K/m) [rad/s] (nan for K <= 0).
    damping_bandwidth : float
        w0 [rad/s] (inf without a filter).
    low_frequency_damping : float
        B - K (T/2 + td) [Ns/m], the limit of the law's B_eff.
    """

    w: np.ndarray
    K_eff: np.ndarray
    B_eff: np.ndarray
    stiffness_bandwidth: float
    damping_bandwidth: float
    low_frequency_damping: float


def effective_impedance(
    model,
    K: float,
    B: float,
    f0: float | None,
    n: int,
    w: np.ndarray,
    *,
    include_device: bool = True,
) -> EffectiveImpedance:
    """Effective stiffness [N/m] and damping [Ns/m] at frequencies ``w`` [rad/s] (w > 0).

    Seen from the handle; with a structural mode and/or an amplifier lag in
    ``model`` they are included (see the module docstring).
    """
    m, b, _c, _d, T, k = v.model_params(model)
    q = spring_damper_q(K, B, f0, n, k, T)
    w = np.atleast_1d(np.asarray(w, dtype=float))
    if np.any(~np.isfinite(w)) or np.any(w <= 0):
        raise ValueError("interaction frequencies w must be positive and finite [rad/s]")
    wt = w * T
    zoh = -np.expm1(-1j * wt) / (1j * wt)
    Z = q.freq_response(w) * zoh
    el = plant_elements(model)
    if el.has_amp_lag:
        wa = 2.0 * math.pi * el.amp_bw_hz
        Z = Z * (wa / (1j * w + wa))
    if include_device and el.has_mode:
        r, wm = el.mode_mass_ratio, 2.0 * math.pi * el.mode_f_hz
        mu = r * (1.0 - r) * m
        Sc = wm * wm * mu + 1j * w * (2.0 * el.mode_zeta * wm * mu)
        S1 = Z - (1.0 - r) * m * w**2 + 1j * b * w
        Z = -r * m * w**2 + Sc * S1 / (Sc + S1)
    elif include_device:
        Z = Z - m * w**2 + 1j * b * w
    kb = math.sqrt(q.K / m) if q.K > 0 else math.nan
    return EffectiveImpedance(
        w,
        Z.real,
        Z.imag / w,
        kb,
        q.w0 if q.w0 is not None else math.inf,
        q.B - q.K * (T / 2 + k * T),
    )
