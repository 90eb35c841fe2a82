"""Which plant elements matter in a scene's band ("model only what a scene requires").

A device model may carry elements beyond the rigid mass-damper-Coulomb plant
(issue 14): a structural mode, an amplifier lag, stiction and encoder jitter.
A scene keeps an element only when its effect on what the scene computes
exceeds a relative tolerance ``eps`` (default 1 %); otherwise it is dropped
from the simulated device and from the model the predictions use, and the
scene says what it dropped and why.

The rule
--------
*Band.* The linear loop the scene closes is L(z) = Q(z) G(z) with Q(z) the
scene's law (delay included) and G(z) the exact ZOH discretization of the
rigid plant 1/(m s^2 + b s). The band is [0, f_band], f_band the larger of
the loop's gain crossover (highest f with |L| = 1) and phase crossover
(highest f with arg L = -180 deg, where (21) decides stability). It is
reported with each decision (element frequency as a multiple of f_band).
Predictions evaluated at the Nyquist frequency (``passivity``,
``quantization``, ``limit-cycles``: the back-and-forth sum of Q(z) and the
sampled-data passivity condition (13) involve every frequency up to 1/(2T))
widen the band to the Nyquist frequency.

*Mode and amplifier lag (linear elements).* The effect is the relative change
of the uncoupled stability boundary of (21) -- K_max at the law's B, f0, n,
or the gain margin of a general LTI law -- computed exactly from the
closed-loop spectral radius of the ZOH plant with and without the element
(aliasing included), |K_max,e / K_max - 1|. With the band widened to
Nyquist, the effect is also at least max_{f <= 1/(2T)} |Y_e / Y - 1|, the
relative change of the device's continuous motor-side receptance. Kept when
the effect exceeds eps. (A mode's frequency alone is not the criterion: a
lag at 57 x the crossover still moves K_max of the Phantom by 23 %, because
the rigid loop's phase is nearly flat at -180 deg around its crossover.)
A first-order lag adds about 1/(2 pi f_a) to the loop's effective delay
T/2 + t_d, so it moves K_max by roughly (1/(2 pi f_a)) / (T/2 + t_d): the
scale a lag is measured against is the loop's delay, not its crossover.

With a hand on the device (a scene's human or malicious interaction) a mode
is always kept: the hand acts on the handle side, beyond the mode, and the
uncoupled boundary does not bound the coupled loop.

*Encoder jitter.* Kept when its variance is more than eps of the
quantizer's own error variance Delta^2/12: sigma > sqrt(eps / 12) counts
(0.029 counts at eps = 1 %).

*Stiction.* Kept when the breakaway force exceeds the sliding friction by
more than eps: c_static > (1 + eps) c.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np
from scipy.linalg import expm
from scipy.signal import BadCoefficients, tf2ss

from ._core import DeviceModel

__all__ = [
    "DEFAULT_TOLERANCE",
    "ElementDecision",
    "LoopBand",
    "Relevance",
    "assess_elements",
    "dropped_keys",
    "loop_band",
    "stability_boundary",
    "reduced_model",
]

#: Relative effect below which an element is dropped (1 %).
DEFAULT_TOLERANCE = 0.01

_GRID_POINTS = 1000
_F_MIN_HZ = 0.1


class LoopBand(NamedTuple):
    """The frequency band a scene's linear loop lives in.

    Attributes
    ----------
    band_hz : float
        Upper edge f_band [Hz] (at most the Nyquist frequency 1/(2T)).
    crossover_hz : float
        Gain crossover of L = Q G (highest f with |L| >= 1) [Hz] (0 if none).
    phase_crossover_hz : float
        Highest f with arg L = -180 deg [Hz] (0 if none).
    reason : str
        Why the band ends there.
    """

    band_hz: float
    crossover_hz: float
    phase_crossover_hz: float
    reason: str


class ElementDecision(NamedTuple):
    """Whether one plant element is kept, with the figure that decided it.

    Attributes
    ----------
    name : str
        ``"structural mode"``, ``"amplifier lag"``, ``"stiction"`` or ``"encoder jitter"``.
    kept : bool
        The element stays in the simulated device and the predictions' model.
    effect : float
        The element's relative effect (see the module docstring) [-].
    reason : str
        One line: the figure against the tolerance.
    """

    name: str
    kept: bool
    effect: float
    reason: str


class Relevance(NamedTuple):
    """The band and a decision for every element the model carries.

    Attributes
    ----------
    band : LoopBand or None
        The scene's band (None for a model without elements: nothing to decide).
    decisions : tuple of ElementDecision
        One per element present in the model (none for a rigid model).
    tolerance : float
        eps [-].
    """

    band: LoopBand | None
    decisions: tuple[ElementDecision, ...]
    tolerance: float

    @property
    def dropped(self) -> tuple[ElementDecision, ...]:
        """The elements left out."""
        return tuple(d for d in self.decisions if not d.kept)

    @property
    def kept(self) -> tuple[ElementDecision, ...]:
        """The elements modelled."""
        return tuple(d for d in self.decisions if d.kept)


def _zoh(A: np.ndarray, Bu: np.ndarray, T: float) -> tuple[np.ndarray, np.ndarray]:
    n = A.shape[0]
    M = np.zeros((n + 1, n + 1))
    M[:n, :n] = A * T
    M[:n, n] = Bu * T
    E = expm(M)
    return E[:n, :n], E[:n, n]


def _plant_state_space(
    model: Any, *, mode: bool, amp: bool
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Continuous (A, B, C) from command to motor-side position [m/N]."""
    m, b = float(model.m), float(model.b)
    if mode and model.mode_f_hz > 0.0:
        r = float(model.mode_mass_ratio)
        m1, m2, mu = (1.0 - r) * m, r * m, r * (1.0 - r) * m
        w = 2.0 * math.pi * float(model.mode_f_hz)
        km, bm = w * w * mu, 2.0 * float(model.mode_zeta) * w * mu
        A = np.array(
            [
                [0.0, 1.0, 0.0, 0.0],
                [-km / m1, -(b + bm) / m1, km / m1, bm / m1],
                [0.0, 0.0, 0.0, 1.0],
                [km / m2, bm / m2, -km / m2, -bm / m2],
            ]
        )
        Bu = np.array([0.0, 1.0 / m1, 0.0, 0.0])
    else:
        A = np.array([[0.0, 1.0], [0.0, -b / m]])
        Bu = np.array([0.0, 1.0 / m])
    if amp and model.amp_bw_hz > 0.0:
        wa = 2.0 * math.pi * float(model.amp_bw_hz)
        n = A.shape[0]
        A2 = np.zeros((n + 1, n + 1))
        A2[:n, :n] = A
        A2[:n, n] = Bu
        A2[n, n] = -wa
        A = A2
        Bu = np.zeros(n + 1)
        Bu[n] = wa
    C = np.zeros(A.shape[0])
    C[0] = 1.0
    return A, Bu, C


def _discrete_response(model: Any, f_hz: np.ndarray, *, mode: bool, amp: bool) -> np.ndarray:
    """G(e^{j 2 pi f T}) of the exact ZOH plant [m/N] at ``f_hz``."""
    T = float(model.T)
    A, Bu, C = _plant_state_space(model, mode=mode, amp=amp)
    Ad, Bd = _zoh(A, Bu, T)
    z = np.exp(2j * math.pi * f_hz * T)
    eye = np.eye(Ad.shape[0])
    return np.array([C @ np.linalg.solve(zi * eye - Ad, Bd) for zi in z])


def _grid(model: Any, upper_hz: float) -> np.ndarray:
    return np.geomspace(_F_MIN_HZ, upper_hz, _GRID_POINTS)


def _law_polynomials(law: Any, model: Any) -> tuple[np.ndarray, np.ndarray]:
    """Q(z) of the law with the model's delay as (num, den) in powers of z^-1."""
    T = float(model.T)
    k = int(model.delay_samples())
    if law.kind == "lti":
        num = np.asarray(law.num, dtype=float)
        den = np.asarray(law.den, dtype=float)
    else:
        n = law.n if law.has_velocity_filter else 0
        a = math.exp(-2.0 * math.pi * float(law.f0) * T) if n else 0.0
        pole = np.array([1.0, -a])
        den = np.array([1.0])
        for _ in range(n):
            den = np.convolve(den, pole)
        spring = law.K * den
        damper = (law.B / T) * (1.0 - a) ** n * np.array([1.0, -1.0]) if law.B else np.zeros(1)
        size = max(spring.size, damper.size)
        num = np.pad(spring, (0, size - spring.size)) + np.pad(damper, (0, size - damper.size))
    num = np.concatenate([np.zeros(k), num])
    size = max(num.size, den.size)
    return np.pad(num, (0, size - num.size)), np.pad(den, (0, size - den.size))


def _spectral_radius(
    plant: tuple[np.ndarray, np.ndarray, np.ndarray], model: Any, law: Any, gain: float
) -> float:
    """Spectral radius of the uncoupled loop u = -gain Q(z) x1 on the ZOH plant (Ad, Bd, C)."""
    Ad, Bd, C = plant
    num, den = _law_polynomials(law, model)
    # Equal-length z^-1 polynomials are the same coefficients in descending powers of z;
    # the delay's leading zeros make scipy warn about the numerator, harmlessly.
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", BadCoefficients)
        Ac, Bc, Cc, Dc = tf2ss(gain * num, den)
    nc = Ac.shape[0]
    npl = Ad.shape[0]
    M = np.zeros((npl + nc, npl + nc))
    M[:npl, :npl] = Ad - float(Dc[0, 0]) * np.outer(Bd, C)
    if nc:
        M[:npl, npl:] = -np.outer(Bd, Cc[0])
        M[npl:, :npl] = np.outer(Bc[:, 0], C)
        M[npl:, npl:] = Ac
    return float(np.max(np.abs(np.linalg.eigvals(M))))


def stability_boundary(model: Any, law: Any, *, mode: bool = False, amp: bool = False) -> float:
    """The uncoupled stability boundary of (21) on the plant with the chosen elements.

    For a spring-damper or wall law: K_max [N/m] at the law's B, f0, n; for a
    general LTI law: the gain margin (largest factor on Q(z) that keeps the
    loop stable) [-]. Bisection on the closed loop's spectral radius to a
    relative 1e-7; ``math.inf`` when no boundary lies below 1e9.

    Parameters
    ----------
    model : DeviceModel
    law : LawSpec
        The scene's law (``kind``, K, B, f0, n or num/den).
    mode, amp : bool
        Include the model's structural mode / amplifier lag.
    """
    A, Bu, C = _plant_state_space(model, mode=mode, amp=amp)
    plant = (*_zoh(A, Bu, float(model.T)), C)

    def stable(g: float) -> bool:
        if law.kind == "lti":
            return _spectral_radius(plant, model, law, g) < 1.0
        trial = law.with_gains(g, law.B, law.f0, law.n)
        return _spectral_radius(plant, model, trial, 1.0) < 1.0

    lo, hi = 0.0, 1.0
    while stable(hi):
        lo, hi = hi, 2.0 * hi
        if hi > 1e9:
            return math.inf
    while hi - lo > 1e-7 * hi:
        mid = 0.5 * (lo + hi)
        if stable(mid):
            lo = mid
        else:
            hi = mid
    return lo


def _receptance_error(model: Any, band_hz: float, *, mode: bool, amp: bool) -> float:
    """max over f in (0, band_hz] of |Y_e / Y - 1| of the continuous motor-side receptance."""
    f = np.geomspace(_F_MIN_HZ, band_hz, _GRID_POINTS)
    s = 2j * math.pi * f

    def response(with_mode: bool, with_amp: bool) -> np.ndarray:
        A, Bu, C = _plant_state_space(model, mode=with_mode, amp=with_amp)
        eye = np.eye(A.shape[0])
        return np.array([C @ np.linalg.solve(si * eye - A, Bu) for si in s])

    return float(np.max(np.abs(response(mode, amp) / response(False, False) - 1.0)))


def loop_band(model: Any, law: Any, *, to_nyquist: bool = False) -> LoopBand:
    """The band [0, f_band] of the rigid loop L = Q G the scene closes.

    Parameters
    ----------
    model : DeviceModel
        m [kg], b [Ns/m], T [s], td [s] (the rigid part).
    law : LawSpec
        The scene's law; its Q(z) (delay included) is ``law.q(model)``.
    to_nyquist : bool
        The scene asks for a prediction evaluated up to the Nyquist frequency.

    Returns
    -------
    LoopBand
    """
    T = float(model.T)
    nyq = 0.5 / T
    f = _grid(model, nyq * (1.0 - 1e-9))
    L = np.asarray(law.q(model).freq_response(2.0 * math.pi * f)) * _discrete_response(
        model, f, mode=False, amp=False
    )
    above = np.nonzero(np.abs(L) >= 1.0)[0]
    fc = float(f[above[-1]]) if above.size else 0.0
    # arg L = -180 deg: Im L changes sign where Re L < 0.
    im = np.imag(L)
    flips = np.nonzero((np.sign(im[:-1]) != np.sign(im[1:])) & (np.real(L[:-1]) < 0.0))[0]
    fpc = float(f[flips[-1] + 1]) if flips.size else 0.0
    if to_nyquist:
        return LoopBand(
            nyq, fc, fpc, f"Nyquist frequency 1/(2T) = {nyq:g} Hz: a prediction evaluated there"
        )
    band = max(fc, fpc)
    if band == 0.0:
        return LoopBand(nyq, fc, fpc, f"no crossover below Nyquist: band to {nyq:g} Hz")
    which = "gain crossover" if fc >= fpc else "phase crossover"
    return LoopBand(band, fc, fpc, f"loop {which} at {band:.3g} Hz")


def _linear_decision(
    name: str, model: Any, law: Any, band: LoopBand, eps: float, *, mode: bool, amp: bool
) -> ElementDecision:
    freq = model.mode_f_hz if mode else model.amp_bw_hz
    rigid = stability_boundary(model, law)
    with_e = stability_boundary(model, law, mode=mode, amp=amp)
    what = "K_max" if law.kind != "lti" else "gain margin"
    if math.isinf(rigid) and math.isinf(with_e):
        e_stab = 0.0
    elif math.isinf(rigid) or math.isinf(with_e):
        e_stab = math.inf
    else:
        e_stab = abs(with_e / rigid - 1.0)
    text = (
        f"{name} at {freq:g} Hz = {freq / band.band_hz:.3g} x the band ({band.reason}) "
        f"moves the uncoupled {what} (21) by {100 * e_stab:.3g} % ({rigid:.4g} -> {with_e:.4g})"
    )
    effect = e_stab
    if band.band_hz >= 0.5 / float(model.T) * (1.0 - 1e-6):
        e_rec = _receptance_error(model, band.band_hz, mode=mode, amp=amp)
        text += f" and the device receptance below Nyquist by {100 * e_rec:.3g} %"
        effect = max(effect, e_rec)
    text += f" ({'>' if effect > eps else '<='} {100 * eps:g} %)"
    return ElementDecision(name, effect > eps, effect, text)


def assess_elements(
    model: Any,
    law: Any | Sequence[Any],
    *,
    to_nyquist: bool = False,
    coupled: bool = False,
    tolerance: float = DEFAULT_TOLERANCE,
) -> Relevance:
    """Decide, for each element ``model`` carries, whether the scene keeps it.

    Parameters
    ----------
    model : DeviceModel
    law : LawSpec or sequence of LawSpec
        The scene's law, or every law it runs (its environment and each
        experiment's B, f0, n): an element is kept when it matters for any of
        them; the band and the reason are those of the law where its effect
        is largest.
    to_nyquist : bool
        The scene asks for a prediction evaluated at the Nyquist frequency.
    coupled : bool
        Someone touches the device: a structural mode is then always kept (the
        hand acts on the handle side, and the uncoupled boundary the rule
        measures says nothing about the coupled loop).
    tolerance : float
        eps, the relative effect below which an element is dropped [-], in (0, 1).

    Returns
    -------
    Relevance
    """
    if not (0.0 < tolerance < 1.0):
        raise ValueError(
            f"relevance tolerance must be in (0, 1) (a relative effect, e.g. 0.01), got {tolerance}"
        )
    eps = tolerance
    out: list[ElementDecision] = []
    if not model.has_elements:
        return Relevance(None, (), eps)
    laws = list(law) if isinstance(law, Sequence) else [law]
    if not laws:
        raise ValueError("assess_elements needs at least one law (the scene's environment)")
    bands = [loop_band(model, x, to_nyquist=to_nyquist) for x in laws]
    band = max(bands, key=lambda b: b.band_hz)

    def worst(name: str, *, mode: bool, amp: bool) -> ElementDecision:
        found = [
            _linear_decision(name, model, x, b, eps, mode=mode, amp=amp)
            for x, b in zip(laws, bands, strict=True)
        ]
        return max(found, key=lambda d: d.effect)

    if model.mode_f_hz > 0.0 and coupled:
        out.append(
            ElementDecision(
                "structural mode",
                True,
                math.inf,
                f"mode at {model.mode_f_hz:g} Hz kept: the hand acts on the handle side and "
                "the rule's uncoupled K_max (21) does not bound the coupled loop",
            )
        )
    elif model.mode_f_hz > 0.0:
        out.append(worst("structural mode", mode=True, amp=False))
    if model.amp_bw_hz > 0.0:
        out.append(worst("amplifier lag", mode=False, amp=True))
    if model.c_static is not None and model.c_static != model.c:
        c = float(model.c)
        e = math.inf if c == 0.0 else model.c_static / c - 1.0
        out.append(
            ElementDecision(
                "stiction",
                e > eps,
                e,
                f"breakaway c_static = {model.c_static:g} N is {100 * e:.3g} % above c = {c:g} N "
                f"({'>' if e > eps else '<='} {100 * eps:g} %)",
            )
        )
    if model.enc_jitter_counts > 0.0:
        s = float(model.enc_jitter_counts)
        e = 12.0 * s * s
        limit = math.sqrt(eps / 12.0)
        out.append(
            ElementDecision(
                "encoder jitter",
                e > eps,
                e,
                f"sigma = {s:g} counts adds {100 * e:.3g} % to the quantizer's error variance "
                f"Delta^2/12 (kept above sigma = {limit:.3g} counts, {100 * eps:g} %)",
            )
        )
    return Relevance(band, tuple(out), eps)


def dropped_keys(model: Any, relevance: Relevance) -> dict[str, float]:
    """sim:// query keys that switch the dropped elements off (to append to the URI)."""
    keys: dict[str, float] = {}
    for d in relevance.dropped:
        if d.name == "structural mode":
            keys.update(mode_f_hz=0.0, mode_zeta=0.0, mode_mass_ratio=0.0)
        elif d.name == "amplifier lag":
            keys["amp_bw_hz"] = 0.0
        elif d.name == "stiction":
            keys["c_static"] = float(model.c)
        elif d.name == "encoder jitter":
            keys["enc_jitter_counts"] = 0.0
    return keys


def reduced_model(model: Any, relevance: Relevance) -> DeviceModel:
    """A copy of ``model`` without the dropped elements (what the predictions use)."""
    names = {d.name for d in relevance.dropped}
    keep_mode = "structural mode" not in names
    return DeviceModel(
        m=model.m,
        b=model.b,
        c=model.c,
        delta=model.delta,
        T=model.T,
        td=model.td,
        max_force=model.max_force,
        m_std=model.m_std,
        b_std=model.b_std,
        c_std=model.c_std,
        name=model.name,
        description=model.description,
        provenance=model.provenance,
        mode_f_hz=model.mode_f_hz if keep_mode else 0.0,
        mode_zeta=model.mode_zeta if keep_mode else 0.0,
        mode_mass_ratio=model.mode_mass_ratio if keep_mode else 0.0,
        amp_bw_hz=0.0 if "amplifier lag" in names else model.amp_bw_hz,
        c_static=None if "stiction" in names else model.c_static,
        enc_jitter_counts=0.0 if "encoder jitter" in names else model.enc_jitter_counts,
    )
