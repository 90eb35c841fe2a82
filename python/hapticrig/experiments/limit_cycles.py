"""Uncoupled quantization limit cycles (Section VI-B).

Protocol of one trial (configure law, apply excitation, run N ticks, analyse):
the spring-damper law K, B, f0, n is rendered with nobody touching the device;
an impulse of initial velocity ``v0`` starts an oscillation; after the
transient (:func:`settle_time_s`: at least ``settle_s``, and long enough for
the linear loop's slowest mode to decay ``settle_decades`` decades) the next
``analyse_s`` are passed to
:func:`~hapticrig.experiments.detectors.detect_sustained_oscillation`
(sustained reversals in both halves, same span in both halves). The result
reports the amplitude in quantization intervals and the frequency beside the
predictions: the onset of Inequality (53)
(:func:`hapticrig.analysis.quantization.uncoupled_lc_k_max`) and the
friction-free describing-function cycle of Eq. (27)
(:func:`hapticrig.analysis.quantization.predict_limit_cycle`).

:func:`find_uncoupled_onset` raises K over a grid and reports the first K
with a cycle, which the quantization analysis says cannot lie below (53).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

from ..analysis.quantization import predict_limit_cycle, uncoupled_lc_k_max
from ..analysis.stability import uncoupled_k_max, uncoupled_stability
from .detectors import detect_sustained_oscillation
from .laws import LawSpec
from .trials import EXCITATIONS, device_model, impulse_excitation, run_at_gains

__all__ = [
    "LimitCycleOptions",
    "LimitCycleResult",
    "OnsetResult",
    "find_uncoupled_onset",
    "onset_grid",
    "run_uncoupled_limit_cycle",
    "settle_time_s",
]


class LimitCycleOptions(NamedTuple):
    """Settings of the uncoupled limit-cycle trial (units in names).

    Attributes
    ----------
    impulse_velocity_m_s : float
        Initial velocity v0 of the impulse [m/s] (default 0.3).
    excitation : str
        ``"force-pulse"`` (default: an impulse m v0 as the loop's force
        pulse, every device) or ``"initial-velocity"`` (sim only).
    settle_s : float
        Shortest transient discarded before analysis [s] (default 3).
    settle_decades : float
        The transient is lengthened until the slowest mode of the linear loop
        has decayed by 10^-settle_decades (default 3), so a lightly damped
        ring-down is not mistaken for a cycle; capped at ``max_settle_s``.
    max_settle_s : float
        Cap on the transient [s] (default 60).
    analyse_s : float
        Length of the analysis window [s] (default 2).
    min_reversals : int
        Reversals of x_hat required in each half of the window (default 10).
    span_tolerance_counts : float
        Allowed change of the peak-to-peak span between halves (default 1).
    grid_points : int
        Stiffnesses of the onset search (default 40).
    grid_start_fraction, grid_stop_fraction : float
        The onset grid spans these fractions of the stability boundary K_max
        of (21), evenly (default 0.02 .. 0.995): see :func:`onset_grid`.
    """

    impulse_velocity_m_s: float = 0.3
    settle_s: float = 3.0
    settle_decades: float = 3.0
    max_settle_s: float = 60.0
    analyse_s: float = 2.0
    min_reversals: int = 10
    span_tolerance_counts: float = 1.0
    excitation: str = "force-pulse"
    grid_points: int = 40
    grid_start_fraction: float = 0.02
    grid_stop_fraction: float = 0.995


class LimitCycleResult(NamedTuple):
    """Measured against predicted uncoupled limit cycle at one K.

    Attributes
    ----------
    limit_cycle : bool
        Sustained bounded oscillation detected.
    amplitude_counts : float
        Half peak-to-peak of x_hat [quantization intervals].
    frequency_hz : float
        Dominant frequency [Hz] (NaN at rest).
    reason : str
        The detector's one-line explanation.
    K, B, f0, n : float, float, float or None, int
        The law.
    predicted_onset_K : float
        K at which (53) stops holding [N/m]: no cycle can appear below it.
    predicted_limit_cycle : bool
        (53) violated, i.e. cycles are possible (necessary condition only).
    predicted_frequency_hz : float
        w*/(2 pi) of Eq. (27) [Hz] (the friction-free describing function).
    predicted_amplitude_counts : float
        Describing-function amplitude A [intervals] without friction (NaN if none).
    t, x_hat, F_a : numpy.ndarray or None
        The record (kept for plotting; omitted from :meth:`to_dict`).
    """

    limit_cycle: bool
    amplitude_counts: float
    frequency_hz: float
    reason: str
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


def onset_grid(
    model, B: float, f0: float | None, n: int, options: LimitCycleOptions | None = None
) -> list[float]:
    """The stiffnesses of the onset search [N/m], ascending.

    ``grid_points`` values evenly from ``grid_start_fraction`` to
    ``grid_stop_fraction`` of the uncoupled stability boundary K_max (21)
    of (B, f0, n): limit cycles of a stable loop lie below it.
    """
    o = options or LimitCycleOptions()
    if not (o.grid_points >= 2 and 0 < o.grid_start_fraction < o.grid_stop_fraction):
        raise ValueError(
            f"onset grid needs grid_points >= 2 and 0 < grid_start_fraction < "
            f"grid_stop_fraction, got {o.grid_points}, {o.grid_start_fraction}, "
            f"{o.grid_stop_fraction}"
        )
    k_max = uncoupled_k_max(model, B, f0, n)
    if not (math.isfinite(k_max) and k_max > 0):
        raise ValueError(
            f"no finite positive stability boundary K_max for B = {B}, f0 = {f0}, n = {n} "
            f"(got {k_max}): give the onset grid's stiffnesses explicitly (--K)"
        )
    a, b, m = o.grid_start_fraction, o.grid_stop_fraction, o.grid_points
    return [k_max * (a + (b - a) * i / (m - 1)) for i in range(m)]


def _check(o: LimitCycleOptions) -> None:
    if o.excitation not in EXCITATIONS:
        raise ValueError(
            f"excitation {o.excitation!r} is not known; use one of {', '.join(EXCITATIONS)}"
        )
    if not o.impulse_velocity_m_s >= 0:
        raise ValueError(f"impulse velocity must be >= 0, got {o.impulse_velocity_m_s} m/s")
    if not (o.settle_s >= 0 and o.analyse_s > 0):
        raise ValueError(
            f"settle_s must be >= 0 and analyse_s > 0, got {o.settle_s} s and {o.analyse_s} s"
        )


def settle_time_s(
    model, K: float, B: float, f0: float | None, n: int, options: LimitCycleOptions
) -> float:
    """Transient to discard [s]: long enough for the linear loop's slowest mode to decay.

    ``max(settle_s, settle_decades ln(10) / sigma)`` with sigma = -ln(rho)/T
    the decay rate of the slowest closed-loop pole (rho = spectral radius),
    capped at ``max_settle_s``; an unstable loop gets ``settle_s``.
    """
    rho = uncoupled_stability(model, K, B, f0, n).spectral_radius
    if not 0.0 < rho < 1.0:
        return options.settle_s
    sigma = -math.log(rho) / float(model.T)
    need = options.settle_decades * math.log(10.0) / sigma
    return min(max(options.settle_s, need), options.max_settle_s)


def run_uncoupled_limit_cycle(
    device: str,
    K: float,
    B: float,
    f0: float | None,
    n: int,
    options: LimitCycleOptions | None = None,
    *,
    keep_record: bool = False,
    law: LawSpec | None = None,
) -> LimitCycleResult:
    """One uncoupled limit-cycle trial: impulse, wait, look for a sustained cycle.

    Parameters
    ----------
    device : str
        Device URI or model file / shipped name (must have Δ > 0).
    K : float
        Virtual stiffness [N/m].
    B : float
        Virtual damping [Ns/m].
    f0 : float or None
        Low-pass cut-off [Hz].
    n : int
        Filter order.
    options : LimitCycleOptions, optional
        Default ``LimitCycleOptions()``.
    keep_record : bool
        Keep t, x_hat, F_a in the result (for plots).
    law : LawSpec, optional
        Another law family at these gains (e.g. the unilateral wall); default Eq. (15).

    Returns
    -------
    LimitCycleResult
    """
    options = options or LimitCycleOptions()
    _check(options)
    model = device_model(device)
    delta = float(model.delta)
    if not delta > 0:
        raise ValueError(
            f"device {device!r} has no quantization (delta = {delta} m): quantization limit "
            "cycles need delta > 0 (e.g. add ?delta=1.5e-3 to a sim:// URI)"
        )
    o = options
    settle = settle_time_s(model, K, B, f0, n, o)
    rec = run_at_gains(
        device,
        K=K,
        B=B,
        f0=f0,
        n=n,
        duration_s=settle + o.analyse_s,
        excitation=(
            impulse_excitation(o.excitation, model, o.impulse_velocity_m_s)
            if o.impulse_velocity_m_s
            else None
        ),
        law=law,
    )
    det = detect_sustained_oscillation(
        rec.t,
        rec.x_hat,
        delta_m=delta,
        skip_s=settle,
        min_reversals=o.min_reversals,
        span_tolerance_counts=o.span_tolerance_counts,
    )
    onset = uncoupled_lc_k_max(model, B, f0, n)
    pred = predict_limit_cycle(model, K, B, f0, n)
    return LimitCycleResult(
        limit_cycle=det.limit_cycle,
        amplitude_counts=det.amplitude_counts,
        frequency_hz=det.frequency_hz,
        reason=det.reason,
        K=float(K),
        B=float(B),
        f0=None if f0 is None else float(f0),
        n=int(n),
        predicted_onset_K=onset,
        predicted_limit_cycle=bool(K > onset),
        predicted_frequency_hz=pred.w_star / (2 * math.pi),
        predicted_amplitude_counts=pred.amplitude_intervals,
        t=rec.t if keep_record else None,
        x_hat=rec.x_hat if keep_record else None,
        F_a=rec.F_a if keep_record else None,
    )


class OnsetResult(NamedTuple):
    """A K-ramp for the onset of limit cycles.

    Attributes
    ----------
    onset_K : float
        Smallest K of the grid with a limit cycle [N/m] (NaN if none).
    predicted_onset_K : float
        The onset (53) predicts [N/m].
    ratio : float
        onset_K / predicted_onset_K.
    first_cycle : LimitCycleResult or None
        The trial at onset_K.
    trials : tuple
        Every trial, in order.
    """

    onset_K: float
    predicted_onset_K: float
    ratio: float
    first_cycle: Any
    trials: tuple[Any, ...]

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dictionary (trials summarised)."""
        return {
            "onset_K": self.onset_K,
            "predicted_onset_K": self.predicted_onset_K,
            "ratio": self.ratio,
            "first_cycle": None if self.first_cycle is None else self.first_cycle.to_dict(),
            "trials": [
                {
                    "K": t.K,
                    "limit_cycle": t.limit_cycle,
                    "amplitude_counts": t.amplitude_counts,
                    "frequency_hz": t.frequency_hz,
                }
                for t in self.trials
            ],
        }


def find_uncoupled_onset(
    device: str,
    B: float,
    f0: float | None,
    n: int,
    K_grid: Sequence[float] | None = None,
    options: LimitCycleOptions | None = None,
    *,
    stop_at_first: bool = True,
    on_trial: Callable[[LimitCycleResult], None] | None = None,
    law: LawSpec | None = None,
) -> OnsetResult:
    """Raise K over ``K_grid`` (ascending) and report the first limit cycle.

    Parameters
    ----------
    device : str
        Device URI or model file / shipped name.
    B, f0, n
        The law's damping [Ns/m], cut-off [Hz] and filter order.
    K_grid : sequence of float, optional
        Stiffnesses to try [N/m], ascending; default :func:`onset_grid` of
        ``options``.
    options : LimitCycleOptions, optional
    stop_at_first : bool
        Stop at the first cycle (the paper's protocol) or run the whole grid.
    on_trial : callable, optional
        Called with each trial.
    law : LawSpec, optional
        Another law family at these gains (e.g. the unilateral wall); default Eq. (15).

    Returns
    -------
    OnsetResult
    """
    if K_grid is None:
        K_grid = onset_grid(device_model(device), B, f0, n, options)
    grid = [float(k) for k in K_grid]
    if not grid or any(b <= a for a, b in zip(grid, grid[1:], strict=False)):
        raise ValueError(f"K_grid must be a non-empty ascending sequence, got {list(K_grid)}")
    trials = []
    first = None
    for K in grid:
        r = run_uncoupled_limit_cycle(device, K, B, f0, n, options, law=law)
        trials.append(r)
        if on_trial is not None:
            on_trial(r)
        if r.limit_cycle and first is None:
            first = r
            if stop_at_first:
                break
    pred = uncoupled_lc_k_max(device_model(device), B, f0, n)
    onset = first.K if first is not None else math.nan
    return OnsetResult(onset, pred, onset / pred, first, tuple(trials))
