"""One trial of an experiment: configure a law, excite, run N ticks, keep the record.

Every trial, on every device, is one call of :func:`hapticrig.run_law`: the
C++ real-time loop with its safety monitor, the lockstep clock on ``sim://``
and the device's (or the host's) clock on a rig, the same law object, the
same excitation and the same log format. Nothing here looks at the URI's
scheme; what differs between devices is decided by the device layer
(:class:`hapticrig.device.DeviceSpec`).

Excitations (:data:`Excitation`):

* :class:`Impulse` -- a force impulse J [N s], the same on every device: the
  loop's open-loop rectangular force pulse F_p = J / (M T) over the first
  M = ceil(J / (F_max T)) samples, F_max the loop's force limit (one sample
  when there is none), after which the law's force takes over
  (:meth:`hapticrig.loop.ForcePulse.from_impulse`).
* :class:`InitialVelocity` -- the simulator-only impulse: the simulated
  device starts moving at v0 (its ``v0`` URI key). Only an experiment that
  asks for it by name uses it; a rig refuses it.

Scripted users (the malicious touch's primed user and human-like presses)
are elements of the simulated device, given as its URI query keys
(``m_h b_h k_h x_hand F_ext x0 v0``); a rig refuses them with
:class:`ScriptedUserOnHardware`, pointing to the recorded-touch variant.

How trials run (clock on rigs, safety options, log folder, operator hooks)
is set for a block of code with :func:`trial_settings`.
"""

from __future__ import annotations

import contextlib
import contextvars
import itertools
import os
from collections.abc import Callable, Iterator, Mapping
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from ..control import SpringDamperLaw
from ..device import DeviceSpec, SimulatorOnly, device_model
from ..loop import ForcePulse, LoopOptions, run_law
from .laws import LawSpec

__all__ = [
    "EXCITATIONS",
    "Excitation",
    "Impulse",
    "InitialVelocity",
    "Record",
    "ScriptedUserOnHardware",
    "TrialSettings",
    "current_settings",
    "device_model",
    "impulse_excitation",
    "run_at_gains",
    "run_trial",
    "scripted_user_refusal",
    "spring_damper",
    "trial_settings",
]

# LogFlag bits of a tick without a fresh sample (logging/log_record.h).
_NO_SAMPLE = (1 << 0) | (1 << 1)
_TRIAL_NUMBER = itertools.count(1)


class ScriptedUserOnHardware(SimulatorOnly):
    """A simulator-only excitation (a scripted user) was asked of a real device."""


class Impulse(NamedTuple):
    """A force impulse, delivered as the open-loop force pulse of the module docstring.

    Attributes
    ----------
    impulse_Ns : float
        J [N s].
    """

    impulse_Ns: float


class InitialVelocity(NamedTuple):
    """The simulated device starts moving at ``velocity_m_s`` (sim-only).

    Attributes
    ----------
    velocity_m_s : float
        v0 [m/s], the simulated device's ``v0`` key.
    """

    velocity_m_s: float


Excitation = Impulse | InitialVelocity | None

EXCITATIONS = ("force-pulse", "initial-velocity")


def impulse_excitation(kind: str, model: Any, velocity_m_s: float) -> Excitation:
    """The impulse worth ``m v0`` an experiment asks for by name.

    Parameters
    ----------
    kind : str
        ``"force-pulse"`` (an :class:`Impulse` of m v0, every device) or
        ``"initial-velocity"`` (an :class:`InitialVelocity` v0, sim only).
    model : DeviceModel
        Gives m [kg].
    velocity_m_s : float
        v0 [m/s].
    """
    if kind == "force-pulse":
        return Impulse(float(model.m) * float(velocity_m_s))
    if kind == "initial-velocity":
        return InitialVelocity(float(velocity_m_s))
    raise ValueError(f"excitation {kind!r} is not known; use one of {', '.join(EXCITATIONS)}")


class TrialSettings(NamedTuple):
    """How trials run (units in the names; defaults stated).

    Attributes
    ----------
    clock : str or None
        ``None`` (default): the device's natural clock (lockstep on a
        simulated device, host deadlines on a rig); or ``"device"`` /
        ``"host"`` to pace a rig on its reports or on host deadlines.
    loop : callable or None
        Called with the :class:`hapticrig.loop.LoopOptions` of each trial to set
        its safety / real-time options (the same on every device); default
        None keeps the loop's defaults.
    before_open : callable or None
        Called with no argument before each trial opens the device (e.g.
        "let go of the handle").
    after_configure : callable or None
        Called with the opened device's description (dict) after it is
        configured and before the first tick.
    log_dir : str or None
        Keep each trial's log in this directory (default: no log file, the
        records are kept in memory).
    """

    clock: str | None = None
    loop: Callable[[Any], None] | None = None
    before_open: Callable[[], None] | None = None
    after_configure: Callable[[dict[str, Any]], None] | None = None
    log_dir: str | None = None


_SETTINGS: contextvars.ContextVar[TrialSettings | None] = contextvars.ContextVar(
    "hapticrig_trial_settings", default=None
)


@contextlib.contextmanager
def trial_settings(settings: TrialSettings) -> Iterator[TrialSettings]:
    """Use ``settings`` for every trial run inside the ``with`` block."""
    token = _SETTINGS.set(settings)
    try:
        yield settings
    finally:
        _SETTINGS.reset(token)


def current_settings() -> TrialSettings:
    """The settings in force (those of the innermost :func:`trial_settings`)."""
    return _SETTINGS.get() or TrialSettings()


class Record(NamedTuple):
    """One trial's record: the ticks that read a fresh sample (SI units).

    Attributes
    ----------
    t : ndarray
        tick T [s] (on the device clock the tick is the report index).
    x_hat : ndarray
        Measured position [m].
    F_a : ndarray
        Force commanded [N] (after the safety monitor).
    stop_reason : str
        Why the loop ended (``completed``, ``instability``, ...).
    message : str
        The loop's sentence about it.
    pulse_force_N : float
        F_p of an :class:`Impulse` [N] (0 without one).
    pulse_ticks : int
        M, samples of the pulse (0 without one).
    log_path : str or None
        The kept log, if :attr:`TrialSettings.log_dir` was set.
    """

    t: np.ndarray
    x_hat: np.ndarray
    F_a: np.ndarray
    stop_reason: str
    message: str
    pulse_force_N: float
    pulse_ticks: int
    log_path: str | None


def scripted_user_refusal(device: str | DeviceSpec) -> ScriptedUserOnHardware:
    """The error for a scripted (simulated) user asked of the real device ``device``."""
    uri = DeviceSpec.parse(device).uri
    return ScriptedUserOnHardware(
        f"the scripted malicious-touch users (primed, human-like) are simulator scene elements "
        f"and run on sim:// only; {uri!r} is a real device: record a real person's touch "
        "instead (hapticrig validate --experiment malicious-touch --duration SECONDS, or "
        "hapticrig.experiments.record_malicious_touch), which runs the same "
        "vibration detector on the recorded x_hat"
    )


def spring_damper(model: Any, K: float, B: float, f0: float | None, n: int) -> Any:
    """The law of Eq. (15) at the model's sample period (k = 0: the model's t_d is the plant's)."""
    return SpringDamperLaw(
        K=float(K), B=float(B), f0=float(f0 or 0.0), n=int(n), k=0, T=float(model.T)
    )


def run_trial(
    device: str | os.PathLike[str] | DeviceSpec,
    law: Any,
    *,
    duration_s: float,
    excitation: Excitation = None,
    scene: Mapping[str, float] | None = None,
    header: Mapping[str, Any] | None = None,
    velocity_brake: bool = True,
    instability_window_s: float | None = None,
) -> Record:
    """Run ``law`` on ``device`` for ``duration_s`` after ``excitation``.

    Parameters
    ----------
    device : str, path-like or DeviceSpec
        Device URI (``#model=`` for a rig's predictions), model file or name.
    law : hapticrig.ControlLaw
        The law (its ``T`` must be the device's period).
    duration_s : float
        Run length [s] (rounded to whole samples by the loop).
    excitation : Impulse, InitialVelocity or None
        The excitation (see the module docstring).
    scene : mapping, optional
        Simulated-device keys of a scripted user (sim:// only).
    header : mapping, optional
        Extra log-header items describing the trial.
    velocity_brake : bool
        Keep the loop's velocity brake (default). An experiment that measures
        a growing motion turns it off: the brake is an interlock that adds
        damping above a speed, not part of the device under test, and would
        damp the growth it measures; the loop's instability detector still
        stops a run-away (the record up to the stop is kept).
    instability_window_s : float, optional
        Window of the loop's instability detector [s]; an experiment that
        knows the period of the motion it excites sets it to about one
        period (the default 0.1 s window cannot see a 3 Hz mode grow).

    Returns
    -------
    Record

    Raises
    ------
    ScriptedUserOnHardware
        A ``scene`` or an :class:`InitialVelocity` for a real device.
    RuntimeError
        The loop ended without a usable record (device error, disconnection,
        watchdog, stop requested); the message is the loop's.
    KeyboardInterrupt
        SIGINT/SIGTERM ended the run (force zeroed first).
    """
    spec = DeviceSpec.parse(device)
    keys = dict(scene or {})
    if keys and not spec.simulated:
        raise scripted_user_refusal(spec)
    if isinstance(excitation, InitialVelocity):
        if not spec.simulated:
            raise ScriptedUserOnHardware(
                f"the initial-velocity impulse is a simulator-only excitation (the simulated "
                f"device starts moving at v0); {spec.uri!r} is a real device: give the impulse "
                "as the loop's force pulse (excitation 'force-pulse', the default; "
                "hapticrig validate --excitation force-pulse)"
            )
        keys["v0"] = float(excitation.velocity_m_s)
    # a scripted user and the initial state are not the plant: the model is the device's
    model = spec.model()
    spec = spec.with_keys(keys)
    s = current_settings()
    options = LoopOptions(rate_hz=1.0 / float(model.T), duration_s=float(duration_s), clock=s.clock)
    # A trial keeps positions and forces only: on the lockstep clock without a log
    # its ticks count virtual time instead of reading the host clock (same forces).
    options.lockstep_timing = False
    if not velocity_brake:
        options.safety.velocity_limit_m_s = 0.0
    if instability_window_s is not None:
        options.safety.instability.window_s = float(instability_window_s)
    if s.loop is not None:
        s.loop(options)
    pulse = None
    if isinstance(excitation, Impulse) and excitation.impulse_Ns != 0.0:
        pulse = ForcePulse.from_impulse(impulse_Ns=float(excitation.impulse_Ns), start_s=0.0)
    info: dict[str, Any] = {
        "experiment_trial": {
            "excitation": None if excitation is None else type(excitation).__name__,
            **({} if excitation is None else excitation._asdict()),
            "model": spec.model_ref,
            **dict(header or {}),
        }
    }

    def before_run(description: dict[str, Any]) -> dict[str, Any]:
        if s.after_configure is not None:
            s.after_configure(description)
        return info

    if s.before_open is not None:
        s.before_open()
    log_path = None
    if s.log_dir is not None:
        Path(s.log_dir).mkdir(parents=True, exist_ok=True)
        name = f"trial-{next(_TRIAL_NUMBER):04d}-K{float(getattr(law, 'K', 0.0)):.6g}.hrlog"
        log_path = str(Path(s.log_dir) / name)
    run = run_law(
        spec,
        law,
        options,
        excitation=pulse,
        log_path=log_path,
        before_run=before_run,
        keep_records=False,
        keep_columns=True,
    )
    summary = run.summary
    reason = str(summary.reason)
    if reason == "interrupted":  # Ctrl-C during a trial ends the experiment
        raise KeyboardInterrupt(str(summary.message))
    if reason not in ("completed", "instability"):
        raise RuntimeError(
            f"trial of {type(law).__name__} on {spec.uri} ended early: {reason}: {summary.message}"
        )
    rec = run.columns  # the records' tick, x_hat_m, force_command_N and flags
    no_sample = rec["flags"] & _NO_SAMPLE
    # None: every tick read a sample (the lockstep clock), no selection to copy
    fresh = (no_sample == 0) if no_sample.any() else None

    def column(name: str) -> np.ndarray:
        return np.array(rec[name] if fresh is None else rec[name][fresh], dtype=np.float64)

    return Record(
        t=column("tick") * float(model.T),
        x_hat=column("x_hat_m"),
        F_a=column("force_command_N"),
        stop_reason=reason,
        message=str(summary.message),
        pulse_force_N=float(run.excitation.get("pulse_force_N", 0.0)) if pulse else 0.0,
        pulse_ticks=int(run.excitation.get("pulse_ticks", 0)) if pulse else 0,
        log_path=log_path,
    )


def run_at_gains(
    device: str | os.PathLike[str] | DeviceSpec,
    *,
    K: float,
    B: float,
    f0: float | None,
    n: int,
    duration_s: float,
    excitation: Excitation = None,
    scene: Mapping[str, float] | None = None,
    law: LawSpec | None = None,
    velocity_brake: bool = True,
    instability_window_s: float | None = None,
) -> Record:
    """Render Eq. (15) on ``device``: :func:`run_trial` with :func:`spring_damper`.

    Parameters
    ----------
    device : str, path-like or DeviceSpec
    K, B : float
        Virtual stiffness [N/m] and damping [Ns/m].
    f0 : float or None
        Cut-off [Hz].
    n : int
        Filter order.
    duration_s : float
        Run length [s].
    excitation : Impulse, InitialVelocity or None
    scene : mapping, optional
        Scripted-user keys (sim:// only).
    law : LawSpec, optional
        Another law family at these gains (e.g. the unilateral wall); default Eq. (15).
    velocity_brake, instability_window_s
        See :func:`run_trial`.
    """
    spec = DeviceSpec.parse(device)
    model = spec.model()
    if law is None:
        obj = spring_damper(model, K, B, f0, n)
    else:
        obj = law.with_gains(K, B, f0, n).build(float(model.T))
    return run_trial(
        spec,
        obj,
        duration_s=duration_s,
        excitation=excitation,
        scene=scene,
        velocity_brake=velocity_brake,
        instability_window_s=instability_window_s,
    )
