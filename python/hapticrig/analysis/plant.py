"""G(z): the zero-order-hold equivalent (Eq. 10) of the device, optionally coupled
to a human impedance Z_h(s) = m_h s + b_h + k_h/s (Eq. 1), from actuator command
to the position the loop feeds back (the encoder's, on the motor side).

Rigid plant (Fig. 2(a), Eq. 9), from actuator force to position::

    G(s) = 1 / ((m + m_h) s^2 + (b + b_h) s + k_h)

Its ZOH equivalent is computed from one matrix exponential of the augmented
matrix [[A T, I T], [0, 0]], whose upper blocks are e^{A T} and
Gamma = int_0^T e^{A s} ds; with E = e^{A T} - I = A Gamma (no cancellation)
and W = z - 1::

    G(z) = (b1 W + g0) / (W^2 - tr(E) W + det(E))

Plant elements (issue 14, :class:`PlantElements`; the same equations as the C++
plant, cpp/src/plant/plant.cc). A structural mode splits the mass m into a
motor side (1 - r) m, where the actuator, the encoder, b and c act, and a
handle side r m (+ m_h, b_h, k_h of the hand), joined by k_m = w^2 mu and
b_m = 2 zeta w mu, mu = r (1 - r) m, w = 2 pi mode_f_hz. An amplifier lag
F_a' = w_a (u - F_a), w_a = 2 pi amp_bw_hz, puts the applied force behind the
command. The linear state (x1, v1, d = x2 - x1, v2, F_a) is discretized
exactly the same way (E = A Gamma), and G(z) is kept in the factored offset
form the analysis needs at tiny T::

    G(z) = gain * prod_i (W - zero_offsets[i]) / prod_j (W - pole_offsets[j])

with pole_offsets = expm1(lambda_j T) from the continuous eigenvalues (the
rigid translation's lambda = 0 exactly when uncoupled), gain = C Gamma B (the
first Markov parameter, > 0), and the n - 1 zeros the eigenvalues of the
zero dynamics (E - Bd E_0 / Bd_0) restricted to x1 = 0. With no elements the
closed forms above are used unchanged.
"""

from __future__ import annotations

import math
from functools import lru_cache
from typing import Any, NamedTuple

import numpy as np

from . import _validate as v

__all__ = [
    "DiscretePlant",
    "HumanImpedance",
    "PlantElements",
    "condition_notes",
    "device_plant",
    "plant_elements",
    "zoh_plant",
]


class HumanImpedance(NamedTuple):
    """Human impedance of Eq. (1): mass m_h [kg], damping b_h [Ns/m], stiffness k_h [N/m]."""

    m_h: float = 0.0
    b_h: float = 0.0
    k_h: float = 0.0


class PlantElements(NamedTuple):
    """The linear plant elements beyond the rigid mass (issue 14); all 0 = rigid.

    Stiction and encoder jitter are not linear and do not enter G(z); the
    conditions that involve friction or quantization say how they treat them.

    Attributes
    ----------
    mode_f_hz : float
        Free-free undamped frequency of the structural mode [Hz]; 0 = no mode.
    mode_zeta : float
        Damping ratio of the mode (>= 0).
    mode_mass_ratio : float
        r = handle mass / total mass, in (0, 1) with a mode.
    amp_bw_hz : float
        Amplifier bandwidth [Hz] of the first-order force lag; 0 = no lag.
    """

    mode_f_hz: float = 0.0
    mode_zeta: float = 0.0
    mode_mass_ratio: float = 0.0
    amp_bw_hz: float = 0.0

    @property
    def has_mode(self) -> bool:
        """A structural mode between motor and handle."""
        return self.mode_f_hz > 0.0

    @property
    def has_amp_lag(self) -> bool:
        """A first-order amplifier lag."""
        return self.amp_bw_hz > 0.0

    @property
    def rigid(self) -> bool:
        """No linear element: G(z) is the rigid plant's."""
        return not (self.has_mode or self.has_amp_lag)

    def names(self) -> tuple[str, ...]:
        """The elements present, as model-file keys ("mode", "amp_lag")."""
        return tuple(
            name for name, on in (("mode", self.has_mode), ("amp_lag", self.has_amp_lag)) if on
        )


RIGID = PlantElements()


def _checked_elements(el: PlantElements) -> PlantElements:
    f = v.non_negative(el.mode_f_hz, "mode_f_hz (structural mode frequency)", "Hz")
    zeta = v.non_negative(el.mode_zeta, "mode_zeta (mode damping ratio)", "")
    r = v.finite(el.mode_mass_ratio, "mode_mass_ratio (handle mass / total mass)", "")
    if f > 0.0 and not 0.0 < r < 1.0:
        raise ValueError(
            f"mode_mass_ratio must be in (0, 1) (handle mass / total mass) with a mode, got {r}; "
            "set mode_f_hz = 0 for a rigid device"
        )
    bw = v.non_negative(el.amp_bw_hz, "amp_bw_hz (amplifier bandwidth)", "Hz")
    if f == 0.0:
        zeta, r = 0.0, 0.0
    return PlantElements(f, zeta, r, bw)


def plant_elements(model: Any) -> PlantElements:
    """The linear plant elements of a DeviceModel (all 0 for a rigid model), validated.

    Parameters
    ----------
    model : hapticrig.DeviceModel
        Reads ``mode_f_hz`` [Hz], ``mode_zeta``, ``mode_mass_ratio``, ``amp_bw_hz`` [Hz]
        when present (a model without these attributes is rigid).

    Returns
    -------
    PlantElements
    """
    return _checked_elements(
        PlantElements(
            getattr(model, "mode_f_hz", 0.0),
            getattr(model, "mode_zeta", 0.0),
            getattr(model, "mode_mass_ratio", 0.0),
            getattr(model, "amp_bw_hz", 0.0),
        )
    )


_MODE_NOTES = {
    "passivity (13)": (
        "general, sufficient: (13) does not involve the mass, so it holds at the motor "
        "node (motor-side mass, b); the mode's spring-damper and the handle mass are a "
        "passive two-port, so the handle port is passive too (with a mode the condition "
        "is sufficient, not necessary)"
    ),
    "stability (21)/(22)": "exact: G(z) of the motor/handle plant, encoder on the motor side",
    "describing function (25-27)": "general: L = G Q with the two-mass G(z)",
    "quantization passivity (44)/(45)": (
        "general: the quantization-error force acts on the motor side, where b and c act; "
        "the energy bound does not involve the mass"
    ),
    "limit cycles (52)/(53)": (
        "general: the back-and-forth motion is the motor side's, where the force, b and c "
        "act; (53) neglects the mode damper's dissipation, as the rigid derivation "
        "neglects inertia (stricter than needed)"
    ),
    "effective impedance": (
        "general: the motor node (motor-side mass, b, law) in series with the mode's "
        "spring-damper, plus the handle mass"
    ),
}
_AMP_NOTES = {
    "passivity (13)": (
        "rigid model only: (13) assumes the held force acts without lag; the amplifier "
        "lag is not included in this result"
    ),
    "stability (21)/(22)": "exact: G(z) includes the amplifier lag state",
    "describing function (25-27)": "general: L = G Q with the lag in G(z)",
    "quantization passivity (44)/(45)": (
        "general: the lag's impulse response is positive with unit area, so the applied "
        "force error never exceeds ||Q||_l1 Delta"
    ),
    "limit cycles (52)/(53)": (
        "generalized: the alternating force reaches the device as tanh(pi amp_bw_hz T) "
        "of its held value, which multiplies |Q|_BAF"
    ),
    "effective impedance": "general: the law's force passes through the lag w_a/(jw + w_a)",
}
_STICTION_NOTE = (
    "conservative: the motion conditions use the sliding friction c; stiction "
    "(c_static > c) only holds the motor at rest"
)
_JITTER_NOTE = (
    "rigid model only: the conditions assume |position error| <= Delta; encoder jitter "
    "(enc_jitter_counts) is not included"
)


def condition_notes(model: Any) -> dict[str, str]:
    """How each analysis condition treats the model's plant elements.

    Parameters
    ----------
    model : hapticrig.DeviceModel

    Returns
    -------
    dict
        Condition (e.g. ``"passivity (13)"``) to a note that starts with "exact",
        "general", "generalized", "conservative" or "rigid model only"; notes of
        several elements on one condition are joined by "; ". Empty for a rigid
        model without stiction or jitter.
    """
    el = plant_elements(model)
    out: dict[str, list[str]] = {}

    def add(notes: dict[str, str], tag: str) -> None:
        for cond, note in notes.items():
            out.setdefault(cond, []).append(f"{tag}: {note}")

    if el.has_mode:
        add(_MODE_NOTES, "mode")
    if el.has_amp_lag:
        add(_AMP_NOTES, "amplifier lag")
    c = float(getattr(model, "c", 0.0))
    c_static = getattr(model, "c_static", None)
    if c_static is not None and float(c_static) > c:
        for cond in ("quantization passivity (44)/(45)", "limit cycles (52)/(53)"):
            out.setdefault(cond, []).append(f"stiction: {_STICTION_NOTE}")
    if float(getattr(model, "enc_jitter_counts", 0.0) or 0.0) > 0.0:
        for cond in (
            "quantization passivity (44)/(45)",
            "limit cycles (52)/(53)",
            "describing function (25-27)",
        ):
            out.setdefault(cond, []).append(f"encoder jitter: {_JITTER_NOTE}")
    return {cond: "; ".join(notes) for cond, notes in out.items()}


class DiscretePlant(NamedTuple):
    """ZOH-equivalent plant G(z) in the offset variable W = z - 1.

    G(z) = gain prod_i (W - zero_offsets[i]) / prod_j (W - pole_offsets[j]), with
    n = len(pole_offsets) poles and n - 1 zeros.

    Attributes
    ----------
    b1, g0 : float
        Numerator b1 W + g0 [m/N] of the rigid plant; in general b1 = gain and
        g0 is the numerator at W = 0, gain prod_i (-zero_offsets[i]).
    trace_E, det_E : float
        Denominator W^2 - trace_E W + det_E of the rigid (second-order) plant;
        nan for a plant of another order (use pole_offsets).
    pole_offsets : numpy.ndarray
        Roots W of the denominator (poles minus one), complex.
    zero_offset : float
        The rigid plant's numerator root minus one (the ZOH zero, near z = -1);
        in general the real zero nearest z = -1.
    T : float
        Sample period [s].
    num, den : numpy.ndarray
        G(z) in ascending powers of z^-1 (for general-law analysis and export).
    gain : float
        Leading numerator coefficient [m/N] (= b1).
    zero_offsets : numpy.ndarray
        All numerator roots W (zeros minus one), complex, n - 1 of them.
    elements : PlantElements
        The elements G(z) was built from (all 0: rigid).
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
    gain: float
    zero_offsets: np.ndarray
    elements: PlantElements = RIGID

    @property
    def order(self) -> int:
        """Number of poles of G(z)."""
        return int(self.pole_offsets.size)

    def at_offset(self, W: np.ndarray) -> np.ndarray:
        """G at z = 1 + W [m/N]."""
        if self.order == 2:
            return (self.b1 * W + self.g0) / (W * W - self.trace_E * W + self.det_E)
        return 1.0 / self.inverse_at_offset(W)

    def inverse_at_offset(self, W: np.ndarray) -> np.ndarray:
        """1/G at z = 1 + W [N/m]."""
        if self.order == 2:
            return (W * W - self.trace_E * W + self.det_E) / (self.b1 * W + self.g0)
        W = np.asarray(W, dtype=complex)
        out = np.full(W.shape, 1.0 / self.gain, dtype=complex)
        for p in self.pole_offsets:
            out = out * (W - p)
        for zr in self.zero_offsets:
            out = out / (W - zr)
        return out

    def freq_response(self, w: np.ndarray) -> np.ndarray:
        """G(e^{j w T}) for ``w`` [rad/s]."""
        return self.at_offset(np.expm1(1j * np.asarray(w, dtype=float) * self.T))


def zoh_plant(
    m: float,
    b: float,
    T: float,
    human: HumanImpedance | None = None,
    elements: PlantElements | None = None,
) -> DiscretePlant:
    """ZOH equivalent G(z) of the device (Eqs. 9, 10), with optional plant elements.

    Parameters
    ----------
    m : float
        Device mass [kg] (the total; a mode splits it into motor and handle sides).
    b : float
        Device viscous damping [Ns/m], motor side (friction corrections add here).
    T : float
        Sample period [s].
    human : HumanImpedance, optional
        Coupled human impedance, on the handle side; None (default) is the
        uncoupled display.
    elements : PlantElements, optional
        Structural mode and amplifier lag; None or all 0 is the rigid plant
        G(s) = 1/((m+m_h) s^2 + (b+b_h) s + k_h).

    Returns
    -------
    DiscretePlant
        From actuator command to the motor-side (encoder) position.
    """
    m = v.positive(m, "mass m", "kg")
    b = v.finite(b, "viscous damping b", "Ns/m")
    T = v.positive(T, "sample period T", "s")
    h = human or HumanImpedance()
    mh = v.non_negative(h.m_h, "human mass m_h", "kg")
    bh = v.non_negative(h.b_h, "human damping b_h", "Ns/m")
    kh = v.non_negative(h.k_h, "human stiffness k_h", "N/m")
    el = _checked_elements(elements or RIGID)
    if el.rigid:
        return _zoh_plant(m, b, T, mh, bh, kh)
    return _zoh_general(m, b, T, mh, bh, kh, el)


def device_plant(
    model: Any, *, extra_damping: float = 0.0, human: HumanImpedance | None = None
) -> DiscretePlant:
    """G(z) of a DeviceModel with its plant elements (the model's m, b, T and elements).

    Parameters
    ----------
    model : hapticrig.DeviceModel
    extra_damping : float, optional
        Added to b [Ns/m] (e.g. the Coulomb describing function 4c/(pi V)).
    human : HumanImpedance, optional
        Coupled human impedance on the handle side.
    """
    m, b, _c, _d, T, _k = v.model_params(model)
    return zoh_plant(m, b + extra_damping, T, human, plant_elements(model))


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
    zo = -g0 / b1
    return DiscretePlant(
        b1, g0, tr, det, offsets, zo, T, num, den, b1, np.array([zo], dtype=complex)
    )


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
    zo = -g0 / b1
    return DiscretePlant(
        b1, g0, tr, det, offsets, zo, T, num, den, b1, np.array([zo], dtype=complex)
    )


def _continuous(
    m: float, b: float, mh: float, bh: float, kh: float, el: PlantElements
) -> tuple[np.ndarray, np.ndarray]:
    """(A, B_u) of the linear plant; state (x1, v1[, d = x2 - x1, v2][, F_a]).

    The equations are those of the C++ plant (Plant::InitGeneral), with the
    handle-side deflection d as a state so that x1 enters only through k_h:
    uncoupled, the rigid translation is an exact eigenvalue 0.
    """
    nx = 2 + (2 if el.has_mode else 0) + (1 if el.has_amp_lag else 0)
    A = np.zeros((nx, nx))
    Bu = np.zeros(nx)
    A[0, 1] = 1.0
    if el.has_mode:
        r = el.mode_mass_ratio
        w = 2.0 * math.pi * el.mode_f_hz
        mu = r * (1.0 - r) * m
        km, bm = w * w * mu, 2.0 * el.mode_zeta * w * mu
        m1, m2 = (1.0 - r) * m, r * m + mh
        # m1 v1' = k_m d + b_m (v2 - v1) - b v1 + F_a
        A[1, 1] = -(b + bm) / m1
        A[1, 2] = km / m1
        A[1, 3] = bm / m1
        # d' = v2 - v1
        A[2, 1] = -1.0
        A[2, 3] = 1.0
        # m2 v2' = -k_m d - b_m (v2 - v1) - b_h v2 - k_h (x1 + d)
        A[3, 0] = -kh / m2
        A[3, 1] = bm / m2
        A[3, 2] = -(km + kh) / m2
        A[3, 3] = -(bm + bh) / m2
    else:
        m1 = m + mh
        A[1, 0] = -kh / m1
        A[1, 1] = -(b + bh) / m1
    if el.has_amp_lag:
        wa = 2.0 * math.pi * el.amp_bw_hz
        A[1, nx - 1] = 1.0 / m1
        A[nx - 1, nx - 1] = -wa
        Bu[nx - 1] = wa
    else:
        Bu[1] = 1.0 / m1
    return A, Bu


def _eigenvalues(A: np.ndarray, kh: float) -> np.ndarray:
    """Eigenvalues of A; the uncoupled translation's 0 exactly (first column zero)."""
    if kh == 0.0:
        return np.concatenate([[0.0 + 0.0j], np.linalg.eigvals(A[1:, 1:]).astype(complex)])
    return np.linalg.eigvals(A).astype(complex)


@lru_cache(maxsize=256)
def _zoh_general(
    m: float, b: float, T: float, mh: float, bh: float, kh: float, el: PlantElements
) -> DiscretePlant:
    """Exact ZOH of the full linear state, in the factored offset form."""
    from scipy.linalg import expm

    from .errors import BoundaryPrecisionError

    A, Bu = _continuous(m, b, mh, bh, kh, el)
    nx = A.shape[0]
    aug = np.zeros((2 * nx, 2 * nx))
    aug[:nx, :nx] = A * T
    aug[:nx, nx:] = np.eye(nx) * T
    gamma = expm(aug)[:nx, nx:]  # int_0^T e^{A s} ds
    E = A @ gamma  # e^{AT} - I without cancellation
    Bd = gamma @ Bu
    gain = float(Bd[0])  # C Bd: the first Markov parameter, > 0 for a ZOH'd position
    if not (math.isfinite(gain) and gain > 0.0):
        raise BoundaryPrecisionError(
            f"the ZOH plant's first Markov parameter C Gamma B = {gain!r} m/N is not "
            f"positive in double precision (T = {T:g} s, elements {el}); G(z) cannot be built"
        )
    poles = np.expm1(_eigenvalues(A, kh) * T)
    # zeros: (W I - E) x = Bd u with x1 = 0  =>  W xi = (E - Bd E_0 / Bd_0)[1:, 1:] xi
    Z = E - np.outer(Bd, E[0]) / gain
    zeros = np.linalg.eigvals(Z[1:, 1:]).astype(complex)
    if not (np.all(np.isfinite(poles)) and np.all(np.isfinite(zeros))):
        raise BoundaryPrecisionError(
            f"the ZOH plant's poles or zeros are not finite in double precision "
            f"(T = {T:g} s, elements {el})"
        )
    g0 = float(np.real(gain * np.prod(-zeros)))
    real_zeros = zeros[np.abs(zeros.imag) <= 1e-12 * np.abs(zeros)]
    near = real_zeros if real_zeros.size else zeros
    zero_offset = float(near[np.argmin(np.abs(near + 2.0))].real)
    if nx == 2:
        tr, det = float(E[0, 0] + E[1, 1]), float(E[0, 0] * E[1, 1] - E[0, 1] * E[1, 0])
    else:
        tr = det = math.nan
    den = np.real(np.poly(1.0 + poles))
    num = np.concatenate([[0.0], gain * np.real(np.poly(1.0 + zeros))])
    return DiscretePlant(gain, g0, tr, det, poles, zero_offset, T, num, den, gain, zeros, el)
