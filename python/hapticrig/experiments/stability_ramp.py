"""Uncoupled stability ramp (Section VI-A): the measured K_max of a device.

Protocol (one trial = configure law, apply excitation, run N ticks, analyse):

1. **Configure** the spring-damper law K, B, f0, n on the device, nobody
   touching it.
2. **Excite** with an impulse worth the initial velocity ``v0`` (``m v0``
   at t = 0, from rest at x = 0): the loop's open-loop force pulse on every
   device (``excitation="force-pulse"``), or, asked for by name, the
   simulator's initial velocity (``"initial-velocity"``, sim only).
3. **Run** ``skip_periods + duration_periods`` periods of the predicted
   boundary oscillation (period 2 pi / w*, w* the phase crossover of the
   friction-corrected loop).
4. **Analyse** ``x_hat`` with :func:`~hapticrig.experiments.detectors.detect_envelope_growth`:
   after ``skip_periods`` of transient, the growth factor of the windowed
   peak envelope (``window_periods`` per window, least-squares over all
   windows) must exceed ``1 + growth_margin`` for the trial to count as
   *growing*; decay below an amplitude floor of ``floor_counts`` counts
   (stiction, or a bounded quantization cycle) is *not growing*.

The ramp raises K geometrically by ``ramp_factor`` from ``k_start`` until a
trial grows (stepping down instead if the first trial already grows), then
bisects the last (not growing, growing) pair until ``(hi - lo) <= rel_tol lo``.
The measured K_max is the middle of the final bracket. By default the ramp
starts at ``start_fraction`` of the friction-corrected prediction (the linear
one when c = 0), so it spends its trials near the boundary; every verdict is
still a measurement, and a wrong prediction only costs trials (the ramp walks
down as well as up).

Predictions reported beside it: the exact linear boundary of Inequality (21)
(:func:`hapticrig.analysis.stability.uncoupled_k_max`) and the
friction-corrected boundary at the impulse's amplitude
(:func:`~hapticrig.experiments.impulse_amplitude.friction_corrected_boundary`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np

from ..analysis.stability import uncoupled_k_max, uncoupled_stability
from .detectors import detect_envelope_growth
from .impulse_amplitude import friction_corrected_boundary
from .laws import LawSpec
from .trials import EXCITATIONS, device_model, impulse_excitation, run_at_gains

__all__ = [
    "StabilityRampOptions",
    "StabilityRampResult",
    "StabilityTrial",
    "measure_uncoupled_k_max",
]


class StabilityRampOptions(NamedTuple):
    """Settings of the stability ramp (units in the names; defaults stated).

    Attributes
    ----------
    impulse_velocity_m_s : float
        Initial velocity v0 given by the impulse [m/s] (default 1.0; the
        impulse is m v0 [N s]).
    excitation : str
        How the impulse is given: ``"force-pulse"`` (default, every device)
        or ``"initial-velocity"`` (the simulated device starts at v0).
    velocity_brake : bool
        Keep the loop's velocity brake during the trials (default False).
        The brake is a safety interlock that adds damping above a speed
        (1 m/s by default); the boundary mode the impulse excites moves at
        about v0 and grows, so a brake damps exactly the growth the ramp
        measures and moves the boundary (on the Phantom, td = 5 ms, B = 0:
        +0.75 % without friction with the 1 m/s brake, +3.5 % with friction
        with a 3 m/s brake). The loop's instability detector stays on and
        stops a run-away; the record up to the stop still shows the growth.
    detector_window_periods : float
        Window of the loop's instability detector, in boundary periods
        (default 1), so it sees the mode the ramp excites (its own 0.1 s
        default is shorter than the Phantom's 0.3 s period). A trial it
        stops before the record holds two analysis windows counts as growing
        (the detector saw five growing windows).
    rel_tol : float
        Bisection stops when the bracket is narrower than ``rel_tol`` times
        its lower end (default 1e-3, i.e. K_max to +-0.05 %).
    ramp_factor : float
        Geometric step of the coarse ramp (default 1.05).
    start_fraction : float
        The ramp starts at this fraction of the friction-corrected
        prediction (default 0.97); ignored when ``k_start_N_per_m`` is given.
    k_start_N_per_m : float or None
        Explicit first K of the ramp [N/m].
    duration_periods : float
        Analysed record length in boundary periods (default 30).
    skip_periods : float
        Transient discarded before analysis, in periods (default 2).
    settle_time_constants : float
        The transient discarded is also at least this many time constants of
        the slowest-decaying closed-loop pole of the predicted loop at the
        boundary other than the boundary pair (default 5; 0: ``skip_periods``
        only). A lightly damped ring (a structural mode's low-frequency pair
        decays with tau = 0.29 s, 18 boundary periods, on the Phantom with a
        60 Hz, zeta = 0.02 mode) otherwise hides the slow growth above the
        boundary in the peak envelope (measured 845 N/m for a 645 N/m boundary;
        651 with the ring skipped). On the shipped rigid devices the other poles
        decay within the 2 periods in 460 of 475 (B, f0, n) settings; the rest
        (B >= 2 Ns/m with f0 <= 30 Hz: slow filter poles) skip up to 11 periods.
    max_skip_periods : float
        Cap on the transient discarded, in periods (default 200).
    window_periods : float
        Envelope window, in periods (default 2).
    growth_margin : float
        Growth per window that counts as growing is > 1 + margin (default 1e-4).
    floor_counts : float
        Amplitude floor in quantization counts (default 20) below which the
        oscillation counts as died out; capped at a tenth of the boundary
        mode's position amplitude so a coarse encoder cannot hide the ring.
    max_trials : int
        Cap on trials (default 80); exceeding it raises RuntimeError.
    """

    impulse_velocity_m_s: float = 1.0
    excitation: str = "force-pulse"
    velocity_brake: bool = False
    detector_window_periods: float = 1.0
    rel_tol: float = 1e-3
    ramp_factor: float = 1.05
    start_fraction: float = 0.97
    k_start_N_per_m: float | None = None
    duration_periods: float = 30.0
    skip_periods: float = 2.0
    settle_time_constants: float = 5.0
    max_skip_periods: float = 200.0
    window_periods: float = 2.0
    growth_margin: float = 1e-4
    floor_counts: float = 20.0
    max_trials: int = 80


class StabilityTrial(NamedTuple):
    """One trial of the ramp: the stiffness tried and the detector's verdict."""

    K_N_per_m: float
    growing: bool
    growth_per_window: float
    final_peak_m: float


class StabilityRampResult(NamedTuple):
    """Measured against predicted uncoupled K_max for one (B, f0, n).

    Attributes
    ----------
    measured_K_max : float
        Middle of the final bracket [N/m].
    bracket : tuple of float
        (largest K not growing, smallest K growing) [N/m].
    predicted_K_max : float
        Exact linear boundary, Inequality (21) [N/m].
    predicted_K_max_friction : float
        Friction-corrected boundary at the impulse's amplitude [N/m].
    impulse_velocity_m_s : float
        v0 [m/s].
    oscillation_velocity_m_s : float
        V, the boundary mode's velocity amplitude the correction uses [m/s].
    ratio : float
        measured / predicted_K_max (linear).
    ratio_friction : float
        measured / predicted_K_max_friction.
    B, f0, n : float, float or None, int
        The law's damping [Ns/m], cut-off [Hz] and filter order.
    trials : tuple of StabilityTrial
        Every trial in the order run.
    simulated_s : float
        Total simulated (or run) time [s].
    """

    measured_K_max: float
    bracket: tuple[float, float]
    predicted_K_max: float
    predicted_K_max_friction: float
    impulse_velocity_m_s: float
    oscillation_velocity_m_s: float
    ratio: float
    ratio_friction: float
    B: float
    f0: float | None
    n: int
    trials: tuple[StabilityTrial, ...]
    simulated_s: float

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dictionary (trials as lists)."""
        d = self._asdict()
        d["bracket"] = list(self.bracket)
        d["trials"] = [t._asdict() for t in self.trials]
        return d


def _period_s(
    model, K: float, B: float, f0: float | None, n: int, extra: float
) -> tuple[float, float]:
    """(period [s] of the boundary oscillation, slowest decay time constant [s] of the
    other closed-loop poles at the boundary, 0 if none decays slower than a sample)."""
    r = uncoupled_stability(model, K, B, f0, n, extra_damping=extra)
    w = r.w_star
    if not (math.isfinite(w) and w > 0):
        raise ValueError(
            f"no phase crossover at K = {K:g} N/m (B = {B:g}, f0 = {f0}, n = {n}): the loop has "
            "no oscillatory stability boundary to ramp towards"
        )
    T = float(model.T)
    z = np.asarray(r.poles, dtype=complex)
    # the boundary pair: the poles nearest e^{+-j w* T}
    crit = np.exp(1j * w * T)
    d = np.minimum(np.abs(z - crit), np.abs(z - np.conj(crit)))
    rest = z[np.argsort(d)[2:]]
    rest = rest[np.abs(rest) > 0.0]
    tau = 0.0
    if rest.size:
        sigma = np.log(np.abs(rest)) / T  # decay rates [1/s], < 0 for stable poles
        slow = float(np.max(sigma))
        if slow < 0.0:
            tau = -1.0 / slow
    return 2.0 * math.pi / w, tau


def measure_uncoupled_k_max(
    device: str,
    B: float,
    f0: float | None,
    n: int,
    options: StabilityRampOptions | None = None,
    *,
    on_trial: Callable[[StabilityTrial], None] | None = None,
    law: LawSpec | None = None,
) -> StabilityRampResult:
    """Measure the uncoupled stability boundary K_max of a device.

    Parameters
    ----------
    device : str
        Device URI (``sim://phantom?td=0.005``) or model file / shipped name.
    B : float
        Virtual damping [Ns/m].
    f0 : float or None
        Low-pass cut-off [Hz] (None with ``n = 0``).
    n : int
        Filter order.
    options : StabilityRampOptions, optional
        Protocol settings (default ``StabilityRampOptions()``).
    on_trial : callable, optional
        Called with each trial as it completes (progress output).
    law : LawSpec, optional
        Another law family at these gains (e.g. the unilateral wall); default Eq. (15).

    Returns
    -------
    StabilityRampResult

    Raises
    ------
    ValueError
        Bad options, or a configuration without an oscillatory boundary.
    RuntimeError
        If ``max_trials`` is exhausted before the bracket is resolved.
    """
    o = options or StabilityRampOptions()
    if not o.impulse_velocity_m_s > 0:
        raise ValueError(f"impulse velocity must be positive, got {o.impulse_velocity_m_s} m/s")
    if not 0 < o.rel_tol < 0.5:
        raise ValueError(f"rel_tol must be in (0, 0.5), got {o.rel_tol}")
    if not o.ramp_factor > 1:
        raise ValueError(f"ramp_factor must be > 1, got {o.ramp_factor}")
    if not (math.isfinite(o.settle_time_constants) and o.settle_time_constants >= 0):
        raise ValueError(
            f"settle_time_constants must be >= 0 (0: skip_periods only), got "
            f"{o.settle_time_constants}"
        )
    if not (math.isfinite(o.max_skip_periods) and o.max_skip_periods >= o.skip_periods):
        raise ValueError(
            f"max_skip_periods must be finite and >= skip_periods ({o.skip_periods}), got "
            f"{o.max_skip_periods}"
        )
    if o.excitation not in EXCITATIONS:
        raise ValueError(
            f"excitation {o.excitation!r} is not known; use one of {', '.join(EXCITATIONS)}"
        )
    model = device_model(device)
    v0 = o.impulse_velocity_m_s
    k_lin = uncoupled_k_max(model, B, f0, n)
    if not (math.isfinite(k_lin) and k_lin > 0):
        raise ValueError(
            f"the linear analysis finds no finite positive K_max for B = {B}, f0 = {f0}, n = {n} "
            f"(got {k_lin}); there is no boundary to measure"
        )
    fric = friction_corrected_boundary(model, B, f0, n, v0)
    period, tau = _period_s(model, fric.k_max_N_per_m, B, f0, n, fric.extra_damping_Ns_per_m)
    skip = max(o.skip_periods, min(o.settle_time_constants * tau / period, o.max_skip_periods))
    duration = (skip + o.duration_periods) * period
    # the floor never exceeds a tenth of the expected oscillation (coarse encoders)
    amplitude = fric.velocity_amplitude_m_s * period / (2.0 * math.pi)
    floor = min(o.floor_counts * float(model.delta), 0.1 * amplitude)
    excitation = impulse_excitation(o.excitation, model, v0)
    trials: list[StabilityTrial] = []
    simulated = 0.0

    def grows(K: float) -> bool:
        nonlocal simulated
        if len(trials) >= o.max_trials:
            raise RuntimeError(
                f"stability ramp used all {o.max_trials} trials without resolving K_max "
                f"(bracket so far: {_bracket(trials)}); raise max_trials or rel_tol"
            )
        rec = run_at_gains(
            device,
            K=K,
            B=B,
            f0=f0,
            n=n,
            duration_s=duration,
            excitation=excitation,
            law=law,
            velocity_brake=o.velocity_brake,
            instability_window_s=o.detector_window_periods * period,
        )
        simulated += float(rec.t[-1]) if rec.t.size else 0.0
        analysable = (skip + 2 * o.window_periods) * period
        if rec.stop_reason == "instability" and (rec.t.size == 0 or rec.t[-1] < analysable):
            # the loop's detector saw the force oscillation grow and stopped the run
            peak = float(abs(rec.x_hat).max()) if rec.x_hat.size else math.nan
            trial = StabilityTrial(K, True, math.nan, peak)
        else:
            g = detect_envelope_growth(
                rec.t,
                rec.x_hat,
                period_s=period,
                skip_s=skip * period,
                window_periods=o.window_periods,
                margin=o.growth_margin,
                floor_m=floor,
                hysteresis_m=2.0 * float(model.delta),
            )
            trial = StabilityTrial(K, g.growing, g.growth_per_window, g.final_peak_m)
        trials.append(trial)
        if on_trial is not None:
            on_trial(trial)
        return trial.growing

    K = o.k_start_N_per_m or o.start_fraction * fric.k_max_N_per_m
    if grows(K):
        hi = K
        while True:
            K = K / o.ramp_factor
            if not grows(K):
                lo = K
                break
            hi = K
    else:
        lo = K
        while True:
            K = K * o.ramp_factor
            if grows(K):
                hi = K
                break
            lo = K
    while hi - lo > o.rel_tol * lo:
        mid = 0.5 * (lo + hi)
        if grows(mid):
            hi = mid
        else:
            lo = mid
    measured = 0.5 * (lo + hi)
    return StabilityRampResult(
        measured_K_max=measured,
        bracket=(lo, hi),
        predicted_K_max=k_lin,
        predicted_K_max_friction=fric.k_max_N_per_m,
        impulse_velocity_m_s=v0,
        oscillation_velocity_m_s=fric.velocity_amplitude_m_s,
        ratio=measured / k_lin,
        ratio_friction=measured / fric.k_max_N_per_m,
        B=float(B),
        f0=None if f0 is None else float(f0),
        n=int(n),
        trials=tuple(trials),
        simulated_s=simulated,
    )


def _bracket(trials: list[StabilityTrial]) -> str:
    lo = max((t.K_N_per_m for t in trials if not t.growing), default=math.nan)
    hi = min((t.K_N_per_m for t in trials if t.growing), default=math.nan)
    return f"[{lo:.6g}, {hi:.6g}] N/m"
