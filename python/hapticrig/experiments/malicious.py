"""Malicious touch (Section VI-B): a user who draws energy out of quantization.

Section V-C2 considers the "back-and-forth" trajectory that straddles one
quantization boundary by an infinitesimal distance, crossing it every sample.
On it the quantization error switches between κΔ and (κ-1)Δ, the law answers
with a force alternating about its mean with amplitude |Q(-1)| Δ/2 (for
t_d = 0), viscous damping is negligible and friction takes 2cε per cycle, so
the vibration sustains itself iff |Q(-1)| Δ/2 > c: Inequality (52).

Two scripted users are offered (both are scene elements of the simulated
device: on a real rig the human is a person):

* :class:`PrimedUser` -- the worst case, started on that orbit. The hand is
  *conservative*: a spring about the boundary x_b tuned so the coupled
  mass-hand oscillator rings at half the sample rate,
  k_h = (m + m_h) (π/T)^2, no hand damping, and a constant press F_ext equal
  to the mean display force on the orbit, K (x̂_lo + x̂_hi)/2, so the orbit is
  centred on x_b. The device starts at rest a distance ``offset_m`` below x_b
  (a sample taken at an extreme). Sampled at its extremes, the oscillator
  crosses x_b every sample; the alternating display force is then in phase
  with the velocity, which is the energy-maximising phase of Eqs. (46)-(50),
  and the resonance keeps that phase. A conservative hand supplies no net
  energy over a cycle, so a sustained vibration is energy made by the display
  from quantization; below (52) friction wins and the device sticks.
* :class:`HumanLikePress` -- a light constant press F_ext through a hand
  impedance (m_h, b_h, k_h about x_hand), from rest at x = 0. A sweep of
  presses (:func:`human_like_scripts`) lands the rest position at many
  places relative to a boundary, including the worst one.

The detector is :func:`~hapticrig.experiments.detectors.detect_sustained_oscillation`
on x_hat after the transient; with the primed user the vibration is the
z = -1 alternation (half the sample rate).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

from ..analysis.quantization import malicious_k_max
from ..device import DeviceSpec
from .detectors import detect_sustained_oscillation
from .laws import LawSpec
from .trials import run_at_gains, scripted_user_refusal

__all__ = [
    "HumanLikePress",
    "MaliciousOnsetResult",
    "MaliciousTouchOptions",
    "MaliciousTouchResult",
    "PrimedUser",
    "find_malicious_onset",
    "human_like_scripts",
    "record_malicious_touch",
    "run_malicious_touch",
]


class PrimedUser(NamedTuple):
    """The worst-case user, started on the back-and-forth orbit.

    Attributes
    ----------
    boundary_index : int
        Which count boundary to straddle: x_b = (j - κ) Δ, between the
        readings (j - 1) Δ and j Δ (default 1).
    offset_m : float
        Initial distance below x_b [m] (default 5e-7; much less than Δ, and
        large enough that the hand spring's force at the first reversal,
        k_h offset, exceeds c plus the display force). Below the onset the
        orbit loses 2 (c - |Q(-1)| Δ/2)/k_h of amplitude per sample, so a small
        offset makes a sub-onset orbit die quickly: the detection bias is
        about offset k_h T / (2 c t_run) relative.
    hand_mass_kg : float
        m_h [kg] (default 0).
    """

    boundary_index: int = 1
    offset_m: float = 5e-7
    hand_mass_kg: float = 0.0

    def scene(self, model, kappa: float, K: float) -> dict[str, float]:
        """Simulator scene keys (sim:// query names) for this user at stiffness K [N/m]."""
        delta, T = float(model.delta), float(model.T)
        j = self.boundary_index
        x_b = (j - kappa) * delta
        lo, hi = (j - 1) * delta, j * delta
        k_h = (float(model.m) + self.hand_mass_kg) * (math.pi / T) ** 2
        return {
            "m_h": self.hand_mass_kg,
            "b_h": 0.0,
            "k_h": k_h,
            "x_hand": x_b,
            "F_ext": K * 0.5 * (lo + hi),
            "x0": x_b - self.offset_m,
            "v0": 0.0,
        }

    def describe(self) -> str:
        """One line for tables."""
        return f"primed (boundary {self.boundary_index}, offset {self.offset_m:g} m)"


class HumanLikePress(NamedTuple):
    """A light constant press through a hand impedance (Eq. 1), from rest at 0.

    Attributes
    ----------
    press_N : float
        Exogenous force F_ext [N].
    hand_mass_kg, hand_damping_Ns_per_m, hand_stiffness_N_per_m : float
        m_h [kg], b_h [Ns/m], k_h [N/m].
    hand_position_m : float
        Rest position of the hand spring [m] (default 0).
    """

    press_N: float
    hand_mass_kg: float = 0.1
    hand_damping_Ns_per_m: float = 1.0
    hand_stiffness_N_per_m: float = 100.0
    hand_position_m: float = 0.0

    def scene(self, model, kappa: float, K: float) -> dict[str, float]:
        """Simulator scene keys for this user (K is not needed)."""
        return {
            "m_h": self.hand_mass_kg,
            "b_h": self.hand_damping_Ns_per_m,
            "k_h": self.hand_stiffness_N_per_m,
            "x_hand": self.hand_position_m,
            "F_ext": self.press_N,
            "x0": 0.0,
            "v0": 0.0,
        }

    def describe(self) -> str:
        """One line for tables."""
        return (
            f"press {self.press_N:.4g} N, hand m_h={self.hand_mass_kg:g} kg "
            f"b_h={self.hand_damping_Ns_per_m:g} Ns/m k_h={self.hand_stiffness_N_per_m:g} N/m"
        )


# Two hand impedances of a light grasp (m_h [kg], b_h [Ns/m], k_h [N/m]).
HANDS = ((0.05, 0.5, 50.0), (0.2, 2.0, 300.0))


def human_like_scripts(
    model,
    K: float,
    *,
    presses_per_count: int = 8,
    counts: Sequence[int] = (1, 2),
    hands: Sequence[tuple[float, float, float]] = HANDS,
) -> list[HumanLikePress]:
    """A sweep of light presses that put the rest position all around a boundary.

    At rest under a press F the device sits where the display spring and the
    hand spring balance it. For presses spanning one count of display force
    (K Δ) in ``presses_per_count`` steps, around the boundaries below
    ``counts`` intervals of deflection, the rest position visits every part
    of a quantization interval, including the worst one (the force midway
    between two readings).

    Parameters
    ----------
    model : hapticrig.DeviceModel
    K : float
        Virtual stiffness [N/m] (sets the force per count).
    presses_per_count : int
        Presses per count of force.
    counts : sequence of int
        Deflections (in counts) around which to press.
    hands : sequence of (m_h, b_h, k_h)
        Hand impedances to try.
    """
    delta = float(model.delta)
    out = []
    for m_h, b_h, k_h in hands:
        for j in counts:
            for i in range(presses_per_count):
                x = (j - 1 + (i + 0.5) / presses_per_count) * delta
                press = (K + k_h) * x
                out.append(HumanLikePress(press, m_h, b_h, k_h, 0.0))
    return out


class MaliciousTouchOptions(NamedTuple):
    """Settings of one malicious-touch trial.

    Attributes
    ----------
    settle_s : float
        Transient discarded [s] (default 1).
    analyse_s : float
        Analysis window [s] (default 2).
    min_reversals : int
        Reversals of x_hat required in each half of the window (default 10).
    """

    settle_s: float = 1.0
    analyse_s: float = 2.0
    min_reversals: int = 10


class MaliciousTouchResult(NamedTuple):
    """One malicious-touch trial against the prediction (52).

    Attributes
    ----------
    limit_cycle : bool
    amplitude_counts : float
        Half peak-to-peak of x_hat [intervals] (0.5 for the one-boundary orbit).
    frequency_hz : float
        Dominant frequency [Hz] (1/(2T) for the z = -1 alternation).
    reason : str
    user : str
        Which user (one line).
    K, B, f0, n
        The law.
    predicted_onset_K : float
        K at which (52) stops holding [N/m].
    predicted_limit_cycle : bool
        K above the onset.
    predicted_frequency_hz : float
        1/(2T) [Hz], the back-and-forth orbit's frequency.
    predicted_amplitude_counts : float
        0.5: the orbit straddles one boundary.
    t, x_hat, F_a : numpy.ndarray or None
        The record (for plots; not in :meth:`to_dict`).
    """

    limit_cycle: bool
    amplitude_counts: float
    frequency_hz: float
    reason: str
    user: str
    K: float
    B: float
    f0: float | None
    n: int
    predicted_onset_K: float
    predicted_limit_cycle: bool
    predicted_frequency_hz: float
    predicted_amplitude_counts: float
    t: Any = None
    x_hat: Any = None
    F_a: Any = None

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dictionary without the time histories."""
        d = self._asdict()
        for key in ("t", "x_hat", "F_a"):
            d.pop(key)
        return d


def run_malicious_touch(
    device: str,
    K: float,
    B: float,
    f0: float | None,
    n: int,
    user: PrimedUser | HumanLikePress | None = None,
    options: MaliciousTouchOptions | None = None,
    *,
    keep_record: bool = False,
    law: LawSpec | None = None,
) -> MaliciousTouchResult:
    """One malicious-touch trial: the user touches, the loop runs, look for vibration.

    Parameters
    ----------
    device : str
        Simulated device URI or model file / name (Δ > 0 required).
    K, B : float
        Virtual stiffness [N/m] and damping [Ns/m].
    f0 : float or None
        Cut-off [Hz].
    n : int
        Filter order.
    user : PrimedUser or HumanLikePress, optional
        Default ``PrimedUser()``.
    options : MaliciousTouchOptions, optional
    keep_record : bool
        Keep the time histories in the result.
    law : LawSpec, optional
        Another law family at these gains (e.g. the unilateral wall); default Eq. (15).

    Returns
    -------
    MaliciousTouchResult
    """
    spec, model, kappa = _touch_device(device)
    return _touch_trial(
        spec,
        model,
        kappa,
        malicious_k_max(model, B, f0, n),
        K,
        B,
        f0,
        n,
        user or PrimedUser(),
        _checked_options(options),
        keep_record=keep_record,
        law=law,
    )


def _touch_device(device: str | DeviceSpec) -> tuple[DeviceSpec, Any, float]:
    """(spec, model, κ) of a simulated device with quantization, or the error saying why not."""
    spec = DeviceSpec.parse(device)
    if not spec.simulated:
        raise scripted_user_refusal(spec)
    model = spec.model()
    delta = float(model.delta)
    if not delta > 0:
        raise ValueError(
            f"device {device!r} has no quantization (delta = {delta} m): malicious-touch "
            "vibrations need delta > 0 (e.g. add ?delta=1.5e-3 to a sim:// URI)"
        )
    return spec, model, spec.kappa()


def _checked_options(options: MaliciousTouchOptions | None) -> MaliciousTouchOptions:
    o = options or MaliciousTouchOptions()
    if not (o.settle_s >= 0 and o.analyse_s > 0):
        raise ValueError(
            f"settle_s must be >= 0 and analyse_s > 0, got {o.settle_s} s and {o.analyse_s} s"
        )
    return o


def _touch_trial(
    spec: DeviceSpec,
    model: Any,
    kappa: float,
    onset: float,
    K: float,
    B: float,
    f0: float | None,
    n: int,
    user: PrimedUser | HumanLikePress,
    o: MaliciousTouchOptions,
    *,
    keep_record: bool = False,
    law: LawSpec | None = None,
) -> MaliciousTouchResult:
    """One trial of :func:`run_malicious_touch` given what does not change between
    trials of a search (the device, its model and κ, the prediction (52))."""
    delta = float(model.delta)
    rec = run_at_gains(
        spec,
        K=K,
        B=B,
        f0=f0,
        n=n,
        duration_s=o.settle_s + o.analyse_s,
        scene=user.scene(model, kappa, K),
        law=law,
    )
    det = detect_sustained_oscillation(
        rec.t, rec.x_hat, delta_m=delta, skip_s=o.settle_s, min_reversals=o.min_reversals
    )
    return MaliciousTouchResult(
        limit_cycle=det.limit_cycle,
        amplitude_counts=det.amplitude_counts,
        frequency_hz=det.frequency_hz,
        reason=det.reason,
        user=user.describe(),
        K=float(K),
        B=float(B),
        f0=None if f0 is None else float(f0),
        n=int(n),
        predicted_onset_K=onset,
        predicted_limit_cycle=bool(K > onset),
        predicted_frequency_hz=0.5 / float(model.T),
        predicted_amplitude_counts=0.5,
        t=rec.t if keep_record else None,
        x_hat=rec.x_hat if keep_record else None,
        F_a=rec.F_a if keep_record else None,
    )


class MaliciousOnsetResult(NamedTuple):
    """Bisection for the primed user's limit-cycle onset.

    Attributes
    ----------
    onset_K : float
        Middle of the final bracket [N/m].
    bracket : tuple of float
        (largest K without a cycle, smallest K with one) [N/m].
    predicted_onset_K : float
        (52) with Δ/2 [N/m].
    ratio : float
        onset_K / predicted_onset_K.
    first_cycle : MaliciousTouchResult
        The trial at the upper end of the bracket.
    trials : tuple of MaliciousTouchResult
    """

    onset_K: float
    bracket: tuple[float, float]
    predicted_onset_K: float
    ratio: float
    first_cycle: MaliciousTouchResult
    trials: tuple[MaliciousTouchResult, ...]

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dictionary (trials summarised)."""
        return {
            "onset_K": self.onset_K,
            "bracket": list(self.bracket),
            "predicted_onset_K": self.predicted_onset_K,
            "ratio": self.ratio,
            "first_cycle": self.first_cycle.to_dict(),
            "trials": [{"K": t.K, "limit_cycle": t.limit_cycle} for t in self.trials],
        }


def find_malicious_onset(
    device: str,
    B: float,
    f0: float | None,
    n: int,
    user: PrimedUser | None = None,
    options: MaliciousTouchOptions | None = None,
    *,
    rel_tol: float = 1e-3,
    start_fraction: float = 0.5,
    max_trials: int = 60,
    on_trial: Callable[[MaliciousTouchResult], None] | None = None,
    law: LawSpec | None = None,
) -> MaliciousOnsetResult:
    """Bisect K for the onset of the primed user's vibration.

    The bracket starts at (``start_fraction``, 1/``start_fraction``) times
    the prediction (52), is widened geometrically until its ends disagree,
    and is then bisected to ``rel_tol``.

    Parameters
    ----------
    device : str
    B, f0, n
        The law's damping [Ns/m], cut-off [Hz] and filter order.
    user : PrimedUser, optional
    options : MaliciousTouchOptions, optional
    rel_tol : float
        Stop when (hi - lo) <= rel_tol lo.
    start_fraction : float
        In (0, 1).
    max_trials : int
    on_trial : callable, optional
    law : LawSpec, optional
        Another law family at these gains (e.g. the unilateral wall); default Eq. (15).

    Returns
    -------
    MaliciousOnsetResult
    """
    if not 0 < start_fraction < 1:
        raise ValueError(f"start_fraction must be in (0, 1), got {start_fraction}")
    if not 0 < rel_tol < 0.5:
        raise ValueError(f"rel_tol must be in (0, 0.5), got {rel_tol}")
    spec, model, kappa = _touch_device(device)
    pred = malicious_k_max(model, B, f0, n)
    if not (math.isfinite(pred) and pred > 0):
        raise ValueError(
            f"prediction (52) gives onset K = {pred} N/m for B = {B}, f0 = {f0}, n = {n}; "
            "there is no positive onset to bracket"
        )
    primed, opts = user or PrimedUser(), _checked_options(options)
    trials: list[MaliciousTouchResult] = []

    def cycles(K: float) -> MaliciousTouchResult:
        if len(trials) >= max_trials:
            raise RuntimeError(
                f"malicious onset search used all {max_trials} trials; raise max_trials"
            )
        r = _touch_trial(spec, model, kappa, pred, K, B, f0, n, primed, opts, law=law)
        trials.append(r)
        if on_trial is not None:
            on_trial(r)
        return r

    lo, hi = start_fraction * pred, pred / start_fraction
    while cycles(lo).limit_cycle:
        lo *= start_fraction
    top = cycles(hi)
    while not top.limit_cycle:
        hi /= start_fraction
        top = cycles(hi)
    while hi - lo > rel_tol * lo:
        mid = 0.5 * (lo + hi)
        r = cycles(mid)
        if r.limit_cycle:
            hi, top = mid, r
        else:
            lo = mid
    onset = 0.5 * (lo + hi)
    return MaliciousOnsetResult(onset, (lo, hi), pred, onset / pred, top, tuple(trials))


def record_malicious_touch(
    device: str | DeviceSpec,
    K: float,
    B: float,
    f0: float | None,
    n: int,
    *,
    duration_s: float,
    settle_s: float = 1.0,
    min_reversals: int = 10,
    keep_record: bool = False,
    law: LawSpec | None = None,
) -> MaliciousTouchResult:
    """Record a real person's touch on ``device`` and look for a sustained vibration.

    The law runs for ``duration_s`` with no excitation while the person
    presses lightly on the handle; after ``settle_s`` the record is analysed
    by :func:`~hapticrig.experiments.detectors.detect_sustained_oscillation`,
    the detector of :func:`run_malicious_touch`, and compared with the onset (52).

    Parameters
    ----------
    device : str or DeviceSpec
        Hardware (or simulated) URI; a rig needs ``#model=`` for the predictions.
    K, B : float
        Virtual stiffness [N/m] and damping [Ns/m].
    f0 : float or None
        Cut-off [Hz].
    n : int
        Filter order.
    duration_s : float
        Recording length [s], > settle_s.
    settle_s : float
        Start of the analysis window [s].
    min_reversals : int
        Reversals required in each half of the window.
    keep_record : bool
        Keep t, x_hat, F_a in the result.
    law : LawSpec, optional
        Another law family at these gains (e.g. the unilateral wall); default Eq. (15).

    Returns
    -------
    MaliciousTouchResult
    """
    if not duration_s > settle_s >= 0:
        raise ValueError(f"duration must exceed the settle time {settle_s} s, got {duration_s} s")
    spec = DeviceSpec.parse(device)
    model = spec.model()
    delta = float(model.delta)
    if not delta > 0:
        raise ValueError(f"the model of {spec.text!r} has no quantization (delta = {delta} m)")
    rec = run_at_gains(spec, K=K, B=B, f0=f0, n=n, duration_s=duration_s, law=law)
    det = detect_sustained_oscillation(
        rec.t, rec.x_hat, delta_m=delta, skip_s=settle_s, min_reversals=min_reversals
    )
    onset = malicious_k_max(model, B, f0, n)
    return MaliciousTouchResult(
        limit_cycle=det.limit_cycle,
        amplitude_counts=det.amplitude_counts,
        frequency_hz=det.frequency_hz,
        reason=det.reason,
        user=f"recorded touch, {duration_s:g} s",
        K=float(K),
        B=float(B),
        f0=None if f0 is None else float(f0),
        n=int(n),
        predicted_onset_K=onset,
        predicted_limit_cycle=bool(K > onset),
        predicted_frequency_hz=0.5 / float(model.T),
        predicted_amplitude_counts=0.5,
        t=rec.t if keep_record else None,
        x_hat=rec.x_hat if keep_record else None,
        F_a=rec.F_a if keep_record else None,
    )
