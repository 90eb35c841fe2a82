"""Run any control law on any device with the real-time loop.

The published API (stable; engineers of issue 12 code against it)::

    import hapticrig as hr
    from hapticrig.loop import (LoopOptions, SafetyOptions, InstabilityOptions,
                                RealtimeOptions, ForcePulse, LoopSummary, LoopRun, run_law)

    opts = LoopOptions(rate_hz=None, duration_s=2.0, clock=None)
    #   rate_hz None: the device's report rate (a sim device runs only at its 1/T);
    #   clock None: the device's natural clock (sim://: "lockstep"; a rig: "host");
    #   keyword-only: watchdog_s=0.1, enable_safety=True, safety=None, realtime=None,
    #   flush_interval_s=0.01, max_consecutive_protocol_errors=3, handle_signals=True.
    opts.safety.max_force_N = 0.0               # SafetyOptions; 0 = the device's limit
    opts.safety.velocity_limit_m_s = 1.0        # 0 = no brake; brake_damping_Ns_per_m = 5.0
    opts.safety.instability.enabled = True      # InstabilityOptions: window_s, growth_ratio, ...
    opts.realtime = RealtimeOptions(fifo_priority=0, lock_memory=False, cpu=-1)
    opts.to_dict()                              # what the log header's "loop" records
    opts.gains = "gains.json"                   # the envelope the C++ loop enforces: refused
    #   before any force (GainsRefused, a ValueError naming the limit) when the law's gains
    #   are outside it or it is bound to another serial / model; a malformed file raises
    #   GainsEnvelopeError (a ValueError naming the field). opts.unsafe = True runs anyway
    #   (header["gains"]["unsafe"] is True; the violations are in run.summary.warnings).
    #   opts.model = "model.json" (or a DeviceModel):
    #   the model the run is for, checked against the envelope's model hash.
    opts.gain_schedule = [{"t_s": 1.0, "K_N_per_m": 300.0},             # a step at 1 s
                          {"t_s": 2.0, "K_N_per_m": 500.0, "ramp_s": 0.5}]  # a ramp of K, B
    #   each change checked by the loop before it takes effect; a refused one keeps the
    #   last allowed gains (record flag "gain_refused", run.summary.gains["events"]).

    law = hr.SpringDamperLaw(K=500.0, B=2.0, f0=50.0, n=2, k=0, T=0.001)
    #   or hr.VirtualWall(...), hr.LtiLaw.from_tf(num, den), or a Python subclass of
    #   hr.ControlLaw (refused on a paced clock when its update cannot keep time).
    #   A law with a period T must match the loop's 1/rate_hz. Or give a factory
    #   law=lambda period_s: hr.SpringDamperLaw(..., T=period_s), called once the device
    #   is open and the loop's period is known.
    exc = ForcePulse(amplitude_N=2.0, duration_s=0.005, start_s=0.0)   # a stated pulse
    exc = ForcePulse.from_impulse(impulse_Ns=0.01, start_s=0.0)        # the Section VI impulse,
    #   F_p = J / (M T) over M = ceil(|J| / (F_max T)) samples; None = no excitation.

    run = run_law(device, law, opts, excitation=exc, log_path=None, log_header=None,
                  before_run=None, keep_records=True)
    #   device: a URI str, any object with a ``uri: str`` attribute (a "#..." fragment is
    #   the host's note and is not passed to the device), or an opened hapticrig Device
    #   (left open for the caller). before_run(description: dict) -> dict | None may
    #   raise to refuse the run (the envelope check); its dict goes into the log header.
    run.summary     # LoopSummary: reason, message, usable, completed, ticks, samples,
                    # overruns, late_ticks, read_timeouts, protocol_errors, saturated_ticks,
                    # brake_ticks, elapsed_s, force_zeroed, statistics (dict), report(), to_dict()
    run.records     # numpy structured array, dtype == hapticrig.logfile.load(p).records.dtype
                    # (hapticrig.loop.RECORD_DTYPE); None when keep_records=False
    run.device      # description dict: uri, kind, name, serial, firmware_version, delta_m,
                    # counts_per_m, max_force_N, force_resolution_N, period_s (a sim device:
                    # serial "SIM-<hash of its plant>", never its model)
    run.header      # the log header written (device, law, excitation, loop, time_origin, ...)
    run.excitation  # header["excitation"]: kind, pulse_force_N, pulse_ticks, pulse_start_tick,
                    # impulse_Ns
    run.log_path    # Path or None
    run.period_s    # the loop period [s]; run.t_s: record time axis tick * period_s [s]

The loop itself is C++ (``cpp/include/hapticrig/loop/realtime_loop.h``): read ->
law -> safety monitor -> write on absolute deadlines (``"host"``), on the device's
reports (``"device"``) or unpaced (``"lockstep"``, the simulator), every tick
logged through a lock-free ring to a crash-safe file (:mod:`hapticrig.logfile`).
The same law object, safety monitor, excitation and log format run on every
device; nothing here branches on the URI's scheme.
"""

from __future__ import annotations

import functools
import json
import os
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ._core import (
    LOG_RECORD_DTYPE,
    ControlLaw,
    Device,
    ForcePulse,
    GainsEnvelopeError,
    GainsRefused,
    InstabilityOptions,
    LoopOptions,
    LoopSummary,
    RealtimeOptions,
    SafetyOptions,
)
from ._core import check_gains_envelope as _check_gains_envelope
from ._core import read_gains_envelope as _read_gains_envelope
from ._core import run_law as _run_law
from .model import calibration_dir
from .version import __version__

__all__ = [
    "RECORD_DTYPE",
    "ForcePulse",
    "GainsEnvelopeError",
    "GainsRefused",
    "InstabilityOptions",
    "LoopOptions",
    "LoopRun",
    "LoopSummary",
    "RealtimeOptions",
    "SafetyOptions",
    "check_gains_envelope",
    "read_gains_envelope",
    "run_law",
]

#: The numpy dtype of one loop record (the log file's record layout).
RECORD_DTYPE: np.dtype = LOG_RECORD_DTYPE

#: Log flags that mean "this tick read no fresh sample" (read timeout, read error).
NO_SAMPLE_FLAGS = 0b11


@dataclass(frozen=True)
class LoopRun:
    """What one run of the loop did.

    Attributes
    ----------
    summary : LoopSummary
        Why and how the run ended (reason, message, counters, statistics).
    records : numpy.ndarray or None
        Every tick's record, the log file's dtype (:data:`RECORD_DTYPE`).
    device : dict
        The device's description (uri, kind, name, serial, firmware_version,
        delta_m [m/count], counts_per_m [counts/m], max_force_N [N],
        force_resolution_N [N], period_s [s]).
    header_json : str
        The log header of the run as JSON text (also when no log was
        written); :attr:`header` is it parsed.
    log_path : Path or None
        The log file written.
    log : dict or None
        The log writer's counters.
    excitation_as_run : dict or None
        The header's ``excitation`` (see :attr:`excitation`), given apart so
        that reading it does not parse the whole header.
    columns : dict or None
        With ``keep_columns``: read-only arrays ``tick``, ``x_hat_m`` [m],
        ``force_command_N`` [N] and ``flags`` holding the records' values
        (one entry a tick), kept without assembling the records.
    """

    summary: LoopSummary
    records: np.ndarray | None
    device: dict[str, Any]
    header_json: str = field(repr=False)
    log_path: Path | None = None
    log: dict[str, Any] | None = field(default=None, repr=False)
    columns: dict[str, np.ndarray] | None = field(default=None, repr=False)
    excitation_as_run: dict[str, Any] | None = field(default=None, repr=False)

    @functools.cached_property
    def header(self) -> dict[str, Any]:
        """The log header of the run (also when no log was written), parsed from
        :attr:`header_json` on first use."""
        return json.loads(self.header_json)

    @property
    def period_s(self) -> float:
        """The loop period T [s]."""
        return float(self.header["law"]["T_s"])

    @property
    def excitation(self) -> dict[str, Any]:
        """The excitation as run: kind, pulse_force_N [N], pulse_ticks, pulse_start_tick,
        impulse_Ns [N s] (the header's ``excitation``)."""
        if self.excitation_as_run is not None:
            return dict(self.excitation_as_run)
        return dict(self.header["excitation"])

    @property
    def t_s(self) -> np.ndarray:
        """Time of each record, ``tick * period_s`` [s]."""
        if self.records is None:
            raise ValueError("this run kept no records (keep_records=False); read its log")
        return self.records["tick"].astype(np.float64) * self.period_s

    @property
    def fresh(self) -> np.ndarray:
        """Mask of the records that read a fresh sample."""
        if self.records is None:
            raise ValueError("this run kept no records (keep_records=False); read its log")
        return (self.records["flags"] & NO_SAMPLE_FLAGS) == 0


def read_gains_envelope(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Read and validate a gains envelope with the C++ reader the loop enforces.

    Parameters
    ----------
    path : path-like
        The ``gains.json`` file.

    Returns
    -------
    dict
        ``file``, ``schema``, ``model_hash``, ``device_serial``, ``model_file``,
        ``limit_basis``, ``criterion`` and ``regions`` (``name``, ``n``, ``f0_Hz``
        [Hz], ``B_Ns_per_m`` [N s/m], ``K_N_per_m`` [N/m] intervals, ``margin``).

    Raises
    ------
    GainsEnvelopeError
        A malformed file (a ``ValueError``; the message names the file and field).
    """
    return dict(_read_gains_envelope(os.fspath(path)))


def check_gains_envelope(
    path: str | os.PathLike[str],
    K: float,
    B: float,
    f0: float,
    n: int,
    *,
    uri: str = "",
    serial: str = "",
    model: object | None = None,
) -> dict[str, Any]:
    """The loop's own check of gains against an envelope file (C++).

    Parameters
    ----------
    path : path-like
        The ``gains.json`` file.
    K : float
        Virtual stiffness [N/m].
    B : float
        Virtual damping [N s/m].
    f0 : float
        Low-pass cut-off [Hz].
    n : int
        Number of first-order low-pass filters.
    uri, serial : str
        The connected device (its serial is checked against ``device_serial``).
    model : path-like, DeviceModel or None
        The model the run is for (checked against the model hash); None: not checked.

    Returns
    -------
    dict
        ``inside`` (bool), ``violations`` (list of str, the binding first),
        ``region`` (str or None), ``limit_K_N_per_m`` [N/m] or None.

    Raises
    ------
    GainsEnvelopeError
        A malformed file.
    """
    if model is not None and isinstance(model, os.PathLike):
        model = os.fspath(model)
    return dict(
        _check_gains_envelope(os.fspath(path), K, B, f0, n, uri=uri, serial=serial, model=model)
    )


@functools.lru_cache(maxsize=8)
def _shipped_models(override: str | None) -> str:
    """calibration_dir() as text, once per process and HAPTICRIG_CALIBRATION_DIR value
    (it resolves paths on disk: a tenth of a millisecond, more than a short run)."""
    return str(calibration_dir())


def _device_argument(device: object) -> str | Device:
    if isinstance(device, (str, Device)):
        text = device
    elif isinstance(getattr(device, "uri", None), str):
        text = device.uri  # type: ignore[attr-defined]
    elif isinstance(device, os.PathLike):
        text = os.fspath(device)
    else:
        raise TypeError(
            f"device must be a URI string, an object with a 'uri' attribute or an opened "
            f"hapticrig Device, got {type(device).__name__}"
        )
    if isinstance(text, str):
        if not text:
            raise ValueError("device URI is empty; give e.g. 'sim://phantom' or 'hid://VID:PID'")
        text = text.split("#", 1)[0]  # the fragment is the host's (#model=...), not the device's
    return text


def run_law(
    device: object,
    law: ControlLaw | Callable[[float], ControlLaw],
    options: LoopOptions | None = None,
    *,
    excitation: ForcePulse | None = None,
    log_path: str | os.PathLike[str] | None = None,
    log_header: dict[str, Any] | None = None,
    before_run: Callable[[dict[str, Any]], dict[str, Any] | None] | None = None,
    keep_records: bool = True,
    keep_columns: bool = False,
) -> LoopRun:
    """Run ``law`` on ``device`` with the real-time loop.

    Parameters
    ----------
    device : str, object with ``uri``, or Device
        A URI (``sim://phantom``, ``hid://VID:PID/SERIAL``, ...), an object
        with a ``uri`` attribute (a ``#`` fragment is dropped), or an opened
        Device, which is left configured for the caller to shut down.
    law : ControlLaw or callable
        Any law, or a factory ``law(period_s) -> ControlLaw`` called with the
        loop period T [s] once the device is open. A law:
        :class:`~hapticrig.control.SpringDamperLaw`,
        :class:`~hapticrig.control.VirtualWall`, :class:`~hapticrig.control.LtiLaw`
        or a Python subclass of :class:`~hapticrig.control.ControlLaw`. It is
        reset before the first tick. A law with a period T [s] must match the
        loop's ``1 / rate_hz``.
    options : LoopOptions, optional
        Rate [Hz], duration [s], clock, watchdog [s], safety and real-time
        options; default ``LoopOptions()`` (10 s at the device's rate on its
        natural clock).
    excitation : ForcePulse, optional
        An open-loop force pulse in place of the law's force (the law still
        runs); None for none.
    log_path : path-like, optional
        Log file to write (every tick, :mod:`hapticrig.logfile`).
    log_header : dict, optional
        Extra members for the log header (which always has ``hapticrig_version``).
    before_run : callable, optional
        ``before_run(description) -> dict | None``, called with the opened
        device's description before the first tick; raise to refuse the run.
        Its dict is merged into the log header.
    keep_records : bool
        Return every tick's record as a numpy array (96 bytes a tick).
    keep_columns : bool
        Return the records' ``tick``, ``x_hat_m`` [m], ``force_command_N``
        [N] and ``flags`` as four arrays (28 bytes a tick; the same values),
        for a caller that needs positions and forces only: with
        ``keep_records=False`` the loop assembles no record at all.

    Returns
    -------
    LoopRun

    Raises
    ------
    ValueError
        Bad options, a rate the simulated device cannot run, a law whose
        period is not the loop's, a Python law too slow for a paced clock, a
        pulse above the force limit, or a bad URI (the message names the value).
    TypeError
        ``device`` or ``law`` of the wrong type.
    """
    opts = LoopOptions() if options is None else options
    if not isinstance(law, ControlLaw) and not callable(law):
        raise TypeError(
            f"law must be a hapticrig ControlLaw (SpringDamperLaw, VirtualWall, LtiLaw or a "
            f"subclass of ControlLaw) or a callable period_s -> ControlLaw, "
            f"got {type(law).__name__}"
        )
    out = _run_law(
        _device_argument(device),
        law,
        opts,
        excitation=excitation,
        log_path=None if log_path is None else os.fspath(log_path),
        log_header={"hapticrig_version": __version__, **(log_header or {})},
        before_run=before_run,
        keep_records=keep_records,
        keep_columns=keep_columns,
        calibration_dir=_shipped_models(os.environ.get("HAPTICRIG_CALIBRATION_DIR")),
    )
    return LoopRun(
        summary=out["summary"],
        records=out["records"],
        device=out["device"],
        header_json=out["header_json"],
        log_path=None if out["log_path"] is None else Path(out["log_path"]),
        log=out["log"],
        columns=out["columns"],
        excitation_as_run=out["excitation"],
    )
