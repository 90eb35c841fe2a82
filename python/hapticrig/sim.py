"""Simulate a scene on the simulated device, in lockstep, as fast as possible.

The plant is the paper's Fig. 2(a): (m + m_h) x'' + (b + b_h) x' + k_h (x -
x_hand) + c sgn(x') = F_a(t - td) + F_ext, Coulomb friction that sticks,
encoder quantization floor(x/Δ + κ) (Fig. 3), sampling at T, ZOH and delay,
integrated exactly between friction events. :func:`simulate` runs the
C++ loop read -> law -> write with the GIL released and returns numpy arrays.

Example::

    from hapticrig.control import SpringDamperLaw
    from hapticrig.sim import simulate

    r = simulate("sim://phantom?td=0.005", SpringDamperLaw(K=200, B=0.5, f0=30, n=2),
                 1.0, impulse_Ns=0.005)
    r.t, r.x, r.x_hat, r.v_hat, r.F_a, r.F_h
"""

from __future__ import annotations

import math
import os
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from ._core import (
    ControlLaw,
    HumanCoupling,
    LifecycleState,
    Plant,
    PlantOptions,
    PlantParameters,
    SimDevice,
    quantize_position,
    run_lockstep,
)
from .device import open_device

__all__ = [
    "HumanCoupling",
    "Plant",
    "PlantOptions",
    "PlantParameters",
    "SimDevice",
    "SimulationError",
    "SimulationResult",
    "quantize_position",
    "simulate",
]


class SimulationError(RuntimeError):
    """A simulation stopped early (e.g. the law returned a non-finite force).

    The message names the tick, the time and the offending value; the
    samples recorded up to and including that tick are in ``partial``.
    """

    def __init__(self, message: str, partial: SimulationResult) -> None:
        super().__init__(message)
        self.partial = partial


class SimulationResult(NamedTuple):
    """Time histories of one simulation, one entry per sample (SI units).

    Attributes
    ----------
    t : ndarray
        Sample time t_i = i T [s].
    x : ndarray
        True position x(t_i) [m].
    x_hat : ndarray
        Quantized position x̂_i read by the loop [m].
    v_hat : ndarray
        The law's velocity estimate v̂_i [m/s] (NaN if the law has none,
        e.g. a pure spring).
    F_a : ndarray
        Actuator command written at t_i [N] (after saturation), applied td later.
    F_h : ndarray
        Force of the human on the device at t_i [N] (0 without a human).
    """

    t: npt.NDArray[np.float64]
    x: npt.NDArray[np.float64]
    x_hat: npt.NDArray[np.float64]
    v_hat: npt.NDArray[np.float64]
    F_a: npt.NDArray[np.float64]
    F_h: npt.NDArray[np.float64]


def _check_finite(name: str, value: float, unit: str) -> float:
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"{name} must be finite, got {value} {unit}")
    return value


def simulate(
    device: SimDevice | str,
    law: ControlLaw,
    duration_s: float,
    *,
    impulse_Ns: float = 0.0,
    x0_m: float | None = None,
    v0_m_s: float | None = None,
    human: HumanCoupling | None = None,
    calibration_dir: str | os.PathLike[str] | None = None,
) -> SimulationResult:
    """Run ``law`` on a simulated device for ``duration_s`` seconds.

    The device is reset to t = 0 at (x0, v0 + impulse/(m + m_h)) and the law
    to rest; round(duration/T) + 1 samples t = 0, T, ..., are recorded. The
    C++ loop runs with the GIL released (a Python law takes it back per tick).

    Parameters
    ----------
    device : SimDevice or str
        A simulated device, or a URI / model name opened with
        :func:`hapticrig.device.open_device` (e.g. ``"sim://phantom?c=0"``).
        A device given is left active at the end; one opened here is shut down.
    law : ControlLaw
        The virtual environment; its sample period (``law.T``, if it has one)
        must equal the device's T.
    duration_s : float
        Simulated time [s], > 0.
    impulse_Ns : float, optional
        Force impulse [N s] applied at t = 0, i.e. an added initial velocity
        impulse/(m + m_h).
    x0_m, v0_m_s : float, optional
        Initial position [m] and velocity [m/s]; default the device's own.
    human : HumanCoupling, optional
        Replaces the device's human coupling for this and later runs.
    calibration_dir : path, optional
        Where a URI's shipped model names are looked up.

    Returns
    -------
    SimulationResult
        ``t, x, x_hat, v_hat, F_a, F_h`` as numpy arrays.

    Raises
    ------
    ValueError
        Bad arguments, a device that is not simulated, mismatched T.
    SimulationError
        The run stopped early (non-finite force from the law, the law raised).
    """
    duration_s = _check_finite("duration_s", duration_s, "s")
    impulse_Ns = _check_finite("impulse_Ns", impulse_Ns, "N s")
    if duration_s <= 0.0:
        raise ValueError(f"duration_s must be positive, got {duration_s} s")
    opened_here = isinstance(device, str)
    dev = open_device(device, calibration_dir=calibration_dir) if opened_here else device
    if not isinstance(dev, SimDevice):
        raise ValueError(
            f"simulate needs a simulated device (sim://...), got {type(dev).__name__}; "
            "real devices run on the paced loop"
        )
    try:
        return _run(dev, law, duration_s, impulse_Ns, x0_m, v0_m_s, human)
    finally:
        if opened_here:
            dev.shutdown()


def _run(
    dev: SimDevice,
    law: ControlLaw,
    duration_s: float,
    impulse_Ns: float,
    x0_m: float | None,
    v0_m_s: float | None,
    human: HumanCoupling | None,
) -> SimulationResult:
    T = dev.model.T
    law_T = getattr(law, "T", None)
    if law_T is not None and abs(law_T - T) > 1e-12 * T:
        raise ValueError(
            f"the law's sample period T = {law_T} s differs from the device's T = {T} s; "
            f"build the law with T={T}"
        )
    if human is not None:
        dev.set_human(human)
    mass = dev.model.m + dev.human.m_h
    x0 = dev.x0 if x0_m is None else _check_finite("x0_m", x0_m, "m")
    v0 = (dev.v0 if v0_m_s is None else _check_finite("v0_m_s", v0_m_s, "m/s")) + impulse_Ns / mass
    if dev.state == LifecycleState.unconfigured:
        dev.configure()
    if dev.state == LifecycleState.inactive:
        dev.activate()
    dev.reset_state(x0, v0)  # the device's configured x0, v0 stay as they are
    law.reset()
    num_ticks = int(round(duration_s / T)) + 1
    summary, rec = run_lockstep(dev, law, num_ticks)
    result = SimulationResult(
        t=rec["t"],
        x=rec["x"],
        x_hat=rec["x_hat"],
        v_hat=rec["v_hat"],
        F_a=rec["F_a"],
        F_h=rec["F_h"],
    )
    if not summary.ok:
        raise SimulationError(summary.message, result)
    return result
