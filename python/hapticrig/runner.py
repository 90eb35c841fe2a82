"""Run the spring-damper (paper Eq. 15) on a device with the real-time loop.

Deprecated and about to go: use :func:`hapticrig.loop.run_law` (any law, any
device) and, for the envelope check, ``hapticrig.commands.run.envelope_guard``.
This module is kept only until its last callers (demo, scene_run, two tests)
have moved; it is now a thin wrapper over ``run_law``.

The loop itself is C++ (``cpp/include/hapticrig/loop/realtime_loop.h``): paced on
absolute CLOCK_MONOTONIC deadlines (``clock="host"``), on the device's reports
(``"device"``) or unpaced (``"lockstep"``), with force saturation, a velocity brake
and an instability detector between the law and the device, and every tick logged
through a lock-free ring to a crash-safe file (:mod:`hapticrig.logfile`). This module
adds the safe-gains envelope check (:mod:`hapticrig.envelope`) before the first tick.
"""

from __future__ import annotations

import os
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .control import SpringDamperLaw
from .envelope import EnvelopeCheck, GainsOutsideEnvelope, check_gains, load_envelope
from .loop import LoopOptions, RealtimeOptions, run_law

__all__ = ["LoopSettings", "RunResult", "run_spring_damper"]


@dataclass(frozen=True)
class LoopSettings:
    """Loop, safety and real-time knobs (units in the names; defaults documented).

    Attributes
    ----------
    watchdog_s : float
        Stop when no fresh device sample arrived for this long [s] (0.1).
    max_force_N : float
        Force saturation [N]; 0 uses the device's limit (0 there: none).
    velocity_limit_m_s : float
        Brake above this speed [m/s] (1.0); 0 disables the brake.
    brake_damping_Ns_per_m : float
        Damping of the brake [Ns/m] (5.0).
    instability_detector : bool
        Stop on a growing force oscillation (True).
    instability_window_s, instability_growth_ratio, instability_growing_windows,
    instability_min_total_growth, instability_min_amplitude_N
        Detector settings (0.1 s, 1.02, 5, 1.25, 0.2 N); see ``safety_monitor.h``.
    fifo_priority : int
        SCHED_FIFO priority, 0 for normal scheduling (0).
    lock_memory : bool
        mlockall before the run (False).
    cpu : int
        Pin the loop thread to this CPU, -1 for no pinning (-1).
    flush_interval_s : float
        Log writer period [s] (0.01); a kill -9 loses at most about this much.
    """

    watchdog_s: float = 0.1
    max_force_N: float = 0.0
    velocity_limit_m_s: float = 1.0
    brake_damping_Ns_per_m: float = 5.0
    instability_detector: bool = True
    instability_window_s: float = 0.1
    instability_growth_ratio: float = 1.02
    instability_growing_windows: int = 5
    instability_min_total_growth: float = 1.25
    instability_min_amplitude_N: float = 0.2
    fifo_priority: int = 0
    lock_memory: bool = False
    cpu: int = -1
    flush_interval_s: float = 0.01


@dataclass(frozen=True)
class RunResult:
    """What a run did.

    Attributes
    ----------
    reason : str
        ``completed``, ``interrupted``, ``stop requested``, ``instability``,
        ``disconnected``, ``device error`` or ``watchdog``.
    message : str
        One sentence on why the run ended.
    ticks, samples, overruns : int
        Ticks that ran (one log record each), ticks that read a fresh sample, and
        deadlines that got no tick. Host clock: ``ticks + overruns`` = deadlines
        elapsed; device clock: ``samples + overruns`` = reports elapsed.
    report : str
        The printed end-of-run statistics.
    summary : dict
        Everything (statistics, counters, device, log writer counters).
    envelope : EnvelopeCheck or None
        The envelope check, if a gains file was given.
    log_path : Path or None
    """

    reason: str
    message: str
    ticks: int
    samples: int
    overruns: int
    report: str
    summary: dict[str, Any] = field(repr=False)
    envelope: EnvelopeCheck | None = None
    log_path: Path | None = None

    @property
    def completed(self) -> bool:
        """The run went through all its deadlines."""
        return self.reason == "completed"


def run_spring_damper(
    device: str,
    K: float,
    B: float,
    f0: float,
    n: int,
    *,
    duration_s: float = 10.0,
    log_path: str | os.PathLike[str] | None = None,
    rate_hz: float | None = None,
    clock: str | None = None,
    gains: str | os.PathLike[str] | None = None,
    unsafe: bool = False,
    settings: LoopSettings | None = None,
    log_header: dict[str, Any] | None = None,
) -> RunResult:
    """Render F = -[K + B H(z)^n D(z)] x̂ on ``device`` for ``duration_s`` seconds.

    Parameters
    ----------
    device : str
        Device URI (``sim://phantom``, ``hid://VID:PID/SERIAL``, ...).
    K : float
        Virtual stiffness [N/m].
    B : float
        Virtual damping [Ns/m].
    f0 : float
        Cut-off of the velocity low-pass filters [Hz].
    n : int
        Number of first-order low-pass filters.
    duration_s : float
        Run length [s]; the loop has ``round(duration_s * rate_hz)`` deadlines.
    log_path : path-like, optional
        Log file to write (every tick).
    rate_hz : float, optional
        Loop rate [Hz], 250..10000; default the device's report rate.
    clock : {"host", "device", "lockstep"}
    gains : path-like, optional
        Safe-gains envelope file; gains outside it are refused unless ``unsafe``.
    unsafe : bool
        Run even outside the envelope (the violation is printed and logged).
    settings : LoopSettings, optional
    log_header : dict, optional
        Extra members for the log header.

    Raises
    ------
    GainsOutsideEnvelope
        Gains (or the device model) outside the envelope and not ``unsafe``.
    ValueError
        Bad gains, rate, clock or URI (the message names the value).
    """
    s = settings or LoopSettings()
    envelope = load_envelope(gains) if gains is not None else None
    outcome: dict[str, EnvelopeCheck] = {}

    def before_run(description: dict[str, Any]) -> dict[str, Any]:
        header: dict[str, Any] = {"envelope": None}
        if envelope is None:
            return header
        check = check_gains(envelope, K, B, f0, n, device_serial=description.get("serial"))
        outcome["check"] = check
        header["envelope"] = {
            "file": envelope["_path"],
            "model_hash": envelope["model_hash"],
            "unsafe": unsafe,
            **check.to_dict(),
        }
        if not check.inside:
            text = "; ".join(check.violations)
            if not unsafe:
                raise GainsOutsideEnvelope(
                    f"gains refused by {envelope['_path']}: {text} (pass --unsafe to run anyway)"
                )
            print(
                f"hapticrig: warning: --unsafe: running outside the envelope: {text}",
                file=sys.stderr,
            )
        return header

    opts = LoopOptions(
        rate_hz=rate_hz,
        duration_s=duration_s,
        clock=clock,
        watchdog_s=s.watchdog_s,
        realtime=RealtimeOptions(
            fifo_priority=s.fifo_priority, lock_memory=s.lock_memory, cpu=s.cpu
        ),
        flush_interval_s=s.flush_interval_s,
    )
    opts.safety.max_force_N = s.max_force_N
    opts.safety.velocity_limit_m_s = s.velocity_limit_m_s
    opts.safety.brake_damping_Ns_per_m = s.brake_damping_Ns_per_m
    i = opts.safety.instability
    i.enabled = s.instability_detector
    i.window_s = s.instability_window_s
    i.growth_ratio = s.instability_growth_ratio
    i.growing_windows = s.instability_growing_windows
    i.min_total_growth = s.instability_min_total_growth
    i.min_amplitude_N = s.instability_min_amplitude_N
    run = run_law(
        device,
        lambda T: SpringDamperLaw(K=K, B=B, f0=f0, n=n, T=T),
        opts,
        log_path=log_path,
        log_header=log_header,
        before_run=before_run,
        keep_records=False,
    )
    summary = run.summary.to_dict()
    summary.update(
        log=run.log,
        log_path=None if run.log_path is None else str(run.log_path),
        device=run.device,
        excitation=run.excitation,
        report=run.summary.report(),
    )
    return RunResult(
        reason=run.summary.reason,
        message=run.summary.message,
        ticks=run.summary.ticks,
        samples=run.summary.samples,
        overruns=run.summary.overruns,
        report=summary["report"],
        summary=summary,
        envelope=outcome.get("check"),
        log_path=run.log_path,
    )
