"""One experiment trial on a real device, through the C++ real-time loop.

A trial is "configure law, apply excitation, run N ticks, load the record":

1. **Configure** the spring-damper law of Eq. (15) in the loop
   (:func:`hapticrig._core.run_spring_damper`, the paced loop of
   ``cpp/include/hapticrig/loop/realtime_loop.h`` with its safety monitor).
2. **Excite**: a force impulse J cannot be given to a real device as an
   initial velocity, so the loop commands it open-loop before the law takes
   over: a rectangular pulse F_p = J / (M T) over the first
   M = ceil(J / (F_max T)) samples, F_max the loop's force limit (one sample
   when J / T is within the limit; ``loop/pulse_excitation.h``). The law runs
   on every sample (its filters follow the motion) but its force replaces the
   pulse only from sample M on.
3. **Run** round(duration T^-1) ticks on the device's own report clock
   (``clock="device"``, default) or on host deadlines (``"host"``); every tick
   is logged to a temporary log file.
4. **Load** the log (:func:`hapticrig.logfile.load`): the ticks that read a
   fresh sample give ``t = tick T`` (the tick index is the device's report
   index on the device clock), ``x_hat`` and the commanded ``F_a``.

If the safety monitor stops the run (instability detector, velocity brake
is only a force change) the record ends there and ``stop_reason`` says why;
the experiments' detectors still analyse what was recorded.

The predictions need the device's model (m, b, c, Δ, T, t_d), which a
hardware device does not report: name it in the URI's fragment,
``hid://1209:4852/SERIAL#model=FILE.json`` (or ``#model=NAME`` of a shipped
model, see :func:`hapticrig.model.load_model`). The fragment is not part of
the device URI given to the loop.

Scripted users (the malicious touch's :class:`PrimedUser` and
:class:`HumanLikePress`) are scene elements of the simulator; on hardware
:func:`record_malicious_touch` records a real person's touch and runs the
same detector.
"""

from __future__ import annotations

import contextlib
import contextvars
import itertools
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from .. import _core, logfile
from .._core import DeviceModel
from ..analysis.quantization import malicious_k_max
from ..model import calibration_dir, load_model
from ..runner import LoopSettings
from .detectors import detect_sustained_oscillation

__all__ = [
    "DeviceRecord",
    "DeviceTrialSettings",
    "ScriptedUserOnHardware",
    "current_settings",
    "device_trial_settings",
    "hardware_model",
    "record_malicious_touch",
    "run_device_trial",
    "split_model",
]

# LogFlag bits of a tick without a fresh sample (logging/log_record.h).
_NO_SAMPLE = (1 << 0) | (1 << 1)
_TRIAL_NUMBER = itertools.count(1)


class ScriptedUserOnHardware(ValueError):
    """A simulator-only excitation (a scripted user) was asked of a real device."""


class DeviceTrialSettings(NamedTuple):
    """How trials run on a real device (units in the names; defaults stated).

    Attributes
    ----------
    clock : str
        ``"device"`` (tick on each fresh report, default) or ``"host"``
        (CLOCK_MONOTONIC deadlines). A simulated device always runs on
        ``"lockstep"`` (no pacing).
    loop : hapticrig.runner.LoopSettings
        Safety and real-time knobs (force limit, velocity brake, instability
        detector, watchdog); default ``LoopSettings()``.
    before_open : callable or None
        Called with no argument before each trial opens the device (e.g.
        "let go of the handle, press Enter").
    after_configure : callable or None
        Called with the opened device's description (dict) after it is
        configured and before the first tick.
    log_dir : str or None
        Keep each trial's log in this directory (default: a temporary file,
        removed after loading).
    simulated_via_loop : bool
        Run sim:// trials through this path too (paced-loop code with the
        lockstep clock, force-pulse impulse, log file) instead of the
        simulator's lockstep run with an initial velocity (default False).
    """

    clock: str = "device"
    loop: LoopSettings = LoopSettings()
    before_open: Callable[[], None] | None = None
    after_configure: Callable[[dict[str, Any]], None] | None = None
    log_dir: str | None = None
    simulated_via_loop: bool = False


_SETTINGS: contextvars.ContextVar[DeviceTrialSettings | None] = contextvars.ContextVar(
    "hapticrig_device_trial_settings", default=None
)


@contextlib.contextmanager
def device_trial_settings(settings: DeviceTrialSettings) -> Iterator[DeviceTrialSettings]:
    """Use ``settings`` for every hardware trial run inside the ``with`` block."""
    token = _SETTINGS.set(settings)
    try:
        yield settings
    finally:
        _SETTINGS.reset(token)


def current_settings() -> DeviceTrialSettings:
    """The settings in force (those of the innermost :func:`device_trial_settings`)."""
    return _SETTINGS.get() or DeviceTrialSettings()


class DeviceRecord(NamedTuple):
    """One hardware trial's record (SI units; the ticks with a fresh sample).

    Attributes
    ----------
    t : ndarray
        tick T [s] (device clock: the report index times T).
    x_hat : ndarray
        Measured position [m].
    F_a : ndarray
        Force commanded [N] (after the safety monitor).
    x : ndarray
        True position: unknown on hardware, all NaN.
    stop_reason : str
        Why the loop ended (``completed``, ``instability``, ...).
    message : str
        The loop's sentence about it.
    pulse_force_N : float
        F_p of the excitation [N].
    pulse_ticks : int
        M, samples of the pulse.
    log_path : str or None
        The kept log, if ``log_dir`` was set.
    """

    t: np.ndarray
    x_hat: np.ndarray
    F_a: np.ndarray
    x: np.ndarray
    stop_reason: str
    message: str
    pulse_force_N: float
    pulse_ticks: int
    log_path: str | None


def split_model(device: str) -> tuple[str, str | None]:
    """``(uri, model spec)`` of ``URI#model=SPEC``; the spec is None without a fragment."""
    uri, sep, fragment = device.partition("#")
    if not sep:
        return device, None
    key, eq, value = fragment.partition("=")
    if key != "model" or not eq or not value:
        raise ValueError(
            f"device fragment {fragment!r} is not understood: name the device's model as "
            f"'{uri}#model=FILE.json' (or a shipped model name)"
        )
    return uri, value


def hardware_model(device: str) -> DeviceModel:
    """The DeviceModel named by a hardware URI's ``#model=`` fragment.

    Raises
    ------
    ValueError
        No fragment: the message says how to name the model.
    """
    uri, spec = split_model(device)
    if spec is None:
        raise ValueError(
            f"device {uri!r} is not simulated and reports no model; the experiments need "
            "its model (m, b, c, delta, T, td) for the predictions: give it as "
            f"'{uri}#model=FILE.json' (hapticrig validate --model FILE)"
        )
    return load_model(spec)


def run_device_trial(
    device: str,
    *,
    K: float,
    B: float,
    f0: float | None,
    n: int,
    duration_s: float,
    impulse_Ns: float = 0.0,
) -> DeviceRecord:
    """Render Eq. (15) on a real device for ``duration_s`` after a force-pulse impulse.

    Parameters
    ----------
    device : str
        Hardware URI, optionally with ``#model=`` (the model's T sets the rate).
    K, B : float
        Virtual stiffness [N/m] and damping [Ns/m].
    f0 : float or None
        Cut-off [Hz].
    n : int
        Filter order.
    duration_s : float
        Run length [s].
    impulse_Ns : float
        Impulse J [N s], delivered as the open-loop pulse of the module docstring.

    Returns
    -------
    DeviceRecord

    Raises
    ------
    RuntimeError
        The loop ended without a usable record (device error, disconnection,
        watchdog, stop requested); the message is the loop's.
    KeyboardInterrupt
        SIGINT/SIGTERM ended the run (force zeroed first).
    """
    s = current_settings()
    uri, spec = split_model(device)
    rate_hz = None if spec is None else 1.0 / float(load_model(spec).T)
    if s.before_open is not None:
        s.before_open()

    def before_run(description: dict[str, Any]) -> dict[str, Any]:
        if s.after_configure is not None:
            s.after_configure(description)
        return {"experiment_trial": {"impulse_Ns": float(impulse_Ns), "model": spec}}

    with contextlib.ExitStack() as stack:
        if s.log_dir is None:
            folder = stack.enter_context(tempfile.TemporaryDirectory(prefix="hapticrig-trial-"))
        else:
            folder = s.log_dir
            Path(folder).mkdir(parents=True, exist_ok=True)
        path = Path(folder) / f"trial-{next(_TRIAL_NUMBER):04d}-K{float(K):.6g}.hrlog"
        loop = s.loop
        summary = _core.run_spring_damper(
            uri,
            float(K),
            float(B),
            float(f0 or 0.0),
            int(n),
            rate_hz=rate_hz,
            duration_s=float(duration_s),
            clock="lockstep" if uri.startswith("sim://") else s.clock,
            log_path=str(path),
            before_run=before_run,
            calibration_dir=str(calibration_dir()),
            watchdog_s=loop.watchdog_s,
            max_force_N=loop.max_force_N,
            velocity_limit_m_s=loop.velocity_limit_m_s,
            brake_damping_Ns_per_m=loop.brake_damping_Ns_per_m,
            instability_detector=loop.instability_detector,
            instability_window_s=loop.instability_window_s,
            instability_growth_ratio=loop.instability_growth_ratio,
            instability_growing_windows=loop.instability_growing_windows,
            instability_min_total_growth=loop.instability_min_total_growth,
            instability_min_amplitude_N=loop.instability_min_amplitude_N,
            fifo_priority=loop.fifo_priority,
            lock_memory=loop.lock_memory,
            cpu=loop.cpu,
            flush_interval_s=loop.flush_interval_s,
            impulse_Ns=float(impulse_Ns),
        )
        reason = str(summary["reason"])
        if reason == "interrupted":  # Ctrl-C during a trial ends the experiment
            raise KeyboardInterrupt(str(summary["message"]))
        if reason not in ("completed", "instability"):
            raise RuntimeError(
                f"trial at K = {K:g} N/m on {uri} ended early: {reason}: {summary['message']}"
            )
        log = logfile.load(path)
        period_s = float(log.header["law"]["T_s"])
        rec = log.records
        fresh = (rec["flags"] & _NO_SAMPLE) == 0
        rec = rec[fresh]
        excitation = summary["excitation"]
        return DeviceRecord(
            t=rec["tick"].astype(np.float64) * period_s,
            x_hat=rec["x_hat_m"].astype(np.float64),
            F_a=rec["force_command_N"].astype(np.float64),
            x=np.full(rec.size, np.nan),
            stop_reason=reason,
            message=str(summary["message"]),
            pulse_force_N=float(excitation["pulse_force_N"]),
            pulse_ticks=int(excitation["pulse_ticks"]),
            log_path=None if s.log_dir is None else str(path),
        )


def scripted_user_refusal(device: str) -> ScriptedUserOnHardware:
    """The error for a scripted (simulated) user asked of the real device ``device``."""
    uri, _ = split_model(device)
    return ScriptedUserOnHardware(
        f"the scripted malicious-touch users (primed, human-like) are simulator scene elements "
        f"and run on sim:// only; {uri!r} is a real device: record a real person's touch "
        "instead (hapticrig validate --experiment malicious-touch --duration SECONDS, or "
        "hapticrig.experiments.device_trials.record_malicious_touch), which runs the same "
        "vibration detector on the recorded x_hat"
    )


def record_malicious_touch(
    device: str,
    K: float,
    B: float,
    f0: float | None,
    n: int,
    *,
    duration_s: float,
    settle_s: float = 1.0,
    min_reversals: int = 10,
    keep_record: bool = False,
) -> Any:
    """Record a real person's touch on ``device`` and look for a sustained vibration.

    The law runs for ``duration_s`` with no excitation while the person
    presses lightly on the handle; after ``settle_s`` the record is analysed
    by :func:`~hapticrig.experiments.detectors.detect_sustained_oscillation`,
    the detector of :func:`~hapticrig.experiments.malicious.run_malicious_touch`,
    and compared with the onset (52).

    Parameters
    ----------
    device : str
        Hardware (or simulated) URI with ``#model=`` for the predictions.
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

    Returns
    -------
    hapticrig.experiments.MaliciousTouchResult
    """
    from .malicious import MaliciousTouchResult

    if not duration_s > settle_s >= 0:
        raise ValueError(f"duration must exceed the settle time {settle_s} s, got {duration_s} s")
    model = hardware_model(device)
    delta = float(model.delta)
    if not delta > 0:
        raise ValueError(f"the model of {device!r} has no quantization (delta = {delta} m)")
    rec = run_device_trial(device, K=K, B=B, f0=f0, n=n, duration_s=duration_s)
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
