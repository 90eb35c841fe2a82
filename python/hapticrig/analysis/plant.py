"""G(z): the zero-order-hold equivalent (Eq. 10) of the device, optionally coupled
to a human impedance Z_h(s) = m_h s + b_h + k_h/s (Eq. 1).

Continuous plant (Eq. 9), from actuator force to position::

    G(s) = 1 / ((m + m_h) s^2 + (b + b_h) s + k_h)

Its ZOH equivalent is computed from one matrix exponential of the augmented
matrix [[A T, I T], [0, 0]], whose upper blocks are e^{A T} and
Gamma = int_0^T e^{A s} ds; with E = e^{A T} - I = A Gamma (no cancellation)
and W = z - 1::

    G(z) = (b1 W + g0) / (W^2 - tr(E) W + det(E))
"""

from __future__ import annotations

import math
from functools import lru_cache
from typing import NamedTuple

import numpy as np

from . import _validate as v

__all__ = ["DiscretePlant", "HumanImpedance", "zoh_plant"]


class HumanImpedance(NamedTuple):
    """Human impedance of Eq. (1): mass m_h [kg], damping b_h [Ns/m], stiffness k_h [N/m]."""

    m_h: float = 0.0
    b_h: float = 0.0
    k_h: float = 0.0


class DiscretePlant(NamedTuple):
    """ZOH-equivalent plant G(z) in the offset variable W = z - 1.

    Attributes
    ----------
    b1, g0 : float
        Numerator b1 W + g0 [m/N].
    trace_E, det_E : float
        Denominator W^2 - trace_E W + det_E.
    pole_offsets : numpy.ndarray
        Roots W of the denominator (poles minus one), complex.
    zero_offset : float
        Root of the numerator minus one (the ZOH zero, near z = -1).
    T : float
        Sample period [s].
    num, den : numpy.ndarray
        G(z) in ascending powers of z^-1 (for general-law analysis and export).
    """

    b1: float
    g0: float
    trace_E: float
    det_E: float
    pole_offsets: np.ndarray
    zero_offset: float
    T: float
    num: np.ndarray
    den: np.ndarray

    def at_offset(self, W: np.ndarray) -> np.ndarray:
        """G at z = 1 + W [m/N]."""
        return (self.b1 * W + self.g0) / (W * W - self.trace_E * W + self.det_E)

    def inverse_at_offset(self, W: np.ndarray) -> np.ndarray:
        """1/G at z = 1 + W [N/m]."""
        return (W * W - self.trace_E * W + self.det_E) / (self.b1 * W + self.g0)

    def freq_response(self, w: np.ndarray) -> np.ndarray:
        """G(e^{j w T}) for ``w`` [rad/s]."""
        return self.at_offset(np.expm1(1j * np.asarray(w, dtype=float) * self.T))


def zoh_plant(m: float, b: float, T: float, human: HumanImpedance | None = None) -> DiscretePlant:
    """ZOH equivalent G(z) of G(s) = 1/((m+m_h) s^2 + (b+b_h) s + k_h) (Eqs. 9, 10).

    Parameters
    ----------
    m : float
        Device mass [kg].
    b : float
        Device viscous damping [Ns/m] (friction corrections add here).
    T : float
        Sample period [s].
    human : HumanImpedance, optional
        Coupled human impedance; None (default) is the uncoupled display.

    Returns
    -------
    DiscretePlant
    """
    m = v.positive(m, "mass m", "kg")
    b = v.finite(b, "viscous damping b", "Ns/m")
    T = v.positive(T, "sample period T", "s")
    h = human or HumanImpedance()
    mh = v.non_negative(h.m_h, "human mass m_h", "kg")
    bh = v.non_negative(h.b_h, "human damping b_h", "Ns/m")
    kh = v.non_negative(h.k_h, "human stiffness k_h", "N/m")
    return _zoh_plant(m, b, T, mh, bh, kh)


def _zoh_mass_damper(M: float, bb: float, T: float) -> DiscretePlant:
    """The kh = 0 case in closed form (no matrix exponential, no scipy import).

    With beta = bb/M: e^{AT} = [[1, g], [0, e^{-beta T}]] and
    Gamma = [[T, (T - g)/beta], [0, g]], g = (1 - e^{-beta T})/beta (= T at beta = 0),
    computed with expm1 so that nothing cancels for small beta T.
    """
    beta = bb / M
    x = beta * T
    if x == 0.0:
        g, h = T, 0.5 * T * T  # g = int_0^T e^{-beta s} ds, h = int_0^T (T - s) e^{-beta s} ds
    elif abs(x) < 0.5:
        # (T - g)/beta = T^2 sum_k (-x)^k/(k + 2)!, summed until it stops changing
        g = -math.expm1(-x) / beta
        term, acc, k = 0.5, 0.0, 0
        while acc + term != acc and k < 60:
            acc += term
            k += 1
            term *= -x / (k + 2)
        h = T * T * acc
    else:
        g = -math.expm1(-x) / beta
        h = (T - g) / beta
    e11 = math.expm1(-x)  # E = e^{AT} - I: [[0, g], [0, e^{-x} - 1]]
    b1 = h / M  # Bd = Gamma [0, 1/M]
    bd1 = g / M
    g0 = g * bd1 - e11 * b1
    tr = e11
    det = 0.0
    offsets = np.array([0.0, e11], dtype=complex)
    num = np.array([0.0, b1, g0 - b1])
    den = np.array([1.0, -(2.0 + tr), 1.0 + tr + det])
    return DiscretePlant(b1, g0, tr, det, offsets, -g0 / b1, T, num, den)


@lru_cache(maxsize=256)
def _zoh_plant(m: float, b: float, T: float, mh: float, bh: float, kh: float) -> DiscretePlant:
    M, bb = m + mh, b + bh
    if kh == 0.0:
        return _zoh_mass_damper(M, bb, T)
    from scipy.linalg import expm

    A = np.array([[0.0, 1.0], [-kh / M, -bb / M]])
    aug = np.zeros((4, 4))
    aug[:2, :2] = A * T
    aug[:2, 2:] = np.eye(2) * T
    big = expm(aug)
    gamma = big[:2, 2:]
    E = A @ gamma
    if kh == 0.0:
        E[0, 0] = 0.0
        E[1, 0] = 0.0
    Bd = gamma @ np.array([0.0, 1.0 / M])
    b1 = float(Bd[0])
    g0 = float(E[0, 1] * Bd[1] - E[1, 1] * Bd[0])
    tr = float(E[0, 0] + E[1, 1])
    det = float(E[0, 0] * E[1, 1] - E[0, 1] * E[1, 0])
    if kh == 0.0:
        offsets = np.array([0.0, E[1, 1]], dtype=complex)
    else:
        disc = complex(tr * tr - 4.0 * det)
        sq = np.sqrt(disc)
        r1 = (tr + sq) / 2.0 if tr >= 0 else (tr - sq) / 2.0
        r2 = det / r1 if r1 != 0 else (tr - sq) / 2.0
        offsets = np.array([r1, r2], dtype=complex)
    num = np.array([0.0, b1, g0 - b1])
    den = np.array([1.0, -(2.0 + tr), 1.0 + tr + det])
    return DiscretePlant(b1, g0, tr, det, offsets, -g0 / b1, T, num, den)
