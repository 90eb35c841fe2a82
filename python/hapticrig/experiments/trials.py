"""Running one trial of an experiment on a device named by a URI.

A trial is "configure law, apply excitation, run N ticks": the C++
spring-damper law (Eq. 15, :class:`hapticrig.control.SpringDamperLaw`) is run
on the device named by a URI by :func:`hapticrig.sim.simulate`, i.e. the C++
lockstep loop (read -> law -> write, the LoopCore the paced loop uses) with
the GIL released. The record keeps what the device reported (``t``,
``x_hat``) and what was commanded (``F_a``); the detectors use only those.

On a simulated device the impulse is simulate's force impulse at t = 0 (an
initial velocity J / m) and the run is the lockstep LoopCore, so results are
bit-identical to the plain simulator; scripted users are scene elements of
the simulated device given as its URI query keys (``m_h b_h k_h x_hand F_ext
x0 v0``), so the experiments depend only on the documented URI grammar.

On any other device (``hid://``, ``usb://``) the same trial runs through the
paced real-time loop with its safety monitor
(:func:`hapticrig.experiments.device_trials.run_device_trial`): the impulse is
an open-loop force pulse J / (M T) over the first M samples within the force
limit, the record is the loop's log, and the model for the predictions is
named in the URI fragment, ``hid://VID:PID/SERIAL#model=FILE.json``. Scripted
users are refused there with a message pointing to the recorded-touch
variant (:func:`~hapticrig.experiments.device_trials.record_malicious_touch`).
"""

from __future__ import annotations

import functools
import os
from collections.abc import Mapping
from pathlib import Path
from typing import NamedTuple
from urllib.parse import quote

import numpy as np

from .._core import DeviceModel
from ..control import SpringDamperLaw
from ..device import SimDevice, open_device
from ..sim import simulate
from .device_trials import (
    DeviceRecord,
    current_settings,
    hardware_model,
    run_device_trial,
    scripted_user_refusal,
    split_model,
)

__all__ = [
    "Record",
    "device_kappa",
    "device_model",
    "device_uri",
    "is_simulated",
    "run_spring_damper",
    "with_query",
]


class Record(NamedTuple):
    """One trial's time histories (SI units; arrays of equal length)."""

    t: np.ndarray
    x_hat: np.ndarray
    F_a: np.ndarray
    x: np.ndarray


def is_simulated(device: str | os.PathLike[str]) -> bool:
    """True when ``device`` names a simulated device (sim://, a model file or name)."""
    return device_uri(device).startswith("sim://")


def device_uri(device: str | os.PathLike[str]) -> str:
    """A URI for ``device``: URIs pass through; a model file or shipped name becomes sim://."""
    text = os.fspath(device)
    if "://" in text:
        return text
    path = Path(text)
    if path.suffix == ".json" or path.is_file():
        return "sim://" + str(path.resolve())
    return "sim://" + text


def with_query(uri: str, keys: Mapping[str, float]) -> str:
    """``uri`` with ``key=value`` items appended to its query (values as repr floats)."""
    if not keys:
        return uri
    items = "&".join(f"{quote(k)}={float(v)!r}" for k, v in keys.items())
    return uri + ("&" if "?" in uri else "?") + items


@functools.lru_cache(maxsize=64)
def _opened(uri: str) -> tuple[DeviceModel, float]:
    if not uri.startswith("sim://"):
        # a real device: the model comes from the URI's #model= fragment, not the device
        return hardware_model(uri), float("nan")
    dev = open_device(uri)
    try:
        if not isinstance(dev, SimDevice):
            raise ValueError(
                f"device {uri!r} is not simulated: the experiments need its model "
                "(m, b, c, delta, T, td) for the predictions and a simulated plant for the "
                "impulse and the scripted users; run them on sim:// or a model file"
            )
        return dev.model, dev.kappa
    finally:
        dev.shutdown()


def device_model(device: str | os.PathLike[str]) -> DeviceModel:
    """The DeviceModel of a device: a simulated one's (URI query overrides applied), or
    the ``#model=`` fragment's of a real one."""
    return _opened(device_uri(device))[0]


def device_kappa(device: str | os.PathLike[str]) -> float:
    """Encoder initialization κ of a simulated device.

    Raises
    ------
    ScriptedUserOnHardware
        For a real device: κ only places the simulator's scripted users.
    """
    uri = device_uri(device)
    if not uri.startswith("sim://"):
        raise scripted_user_refusal(uri)
    return _opened(uri)[1]


def run_spring_damper(
    device: str | os.PathLike[str],
    *,
    K: float,
    B: float,
    f0: float | None,
    n: int,
    duration_s: float,
    impulse_Ns: float = 0.0,
    scene: Mapping[str, float] | None = None,
) -> Record | DeviceRecord:
    """Render Eq. (15) on ``device`` for ``duration_s`` after the given excitation.

    Simulated devices run in lockstep (:func:`hapticrig.sim.simulate`), the
    impulse as an initial velocity; real ones on the paced loop
    (:func:`~hapticrig.experiments.device_trials.run_device_trial`), the
    impulse as an open-loop force pulse, with the settings of
    :func:`~hapticrig.experiments.device_trials.device_trial_settings`.

    Parameters
    ----------
    device : str or path-like
        URI, model file or shipped name.
    K, B : float
        Virtual stiffness [N/m] and damping [Ns/m].
    f0 : float or None
        Cut-off [Hz].
    n : int
        Filter order.
    duration_s : float
        Run length [s] (rounded to whole samples).
    impulse_Ns : float
        Force impulse at t = 0 [N s].
    scene : mapping, optional
        Further simulator scene keys (hand, initial position); simulated
        devices only.

    Returns
    -------
    Record or DeviceRecord
        Both have ``t``, ``x_hat``, ``F_a`` and ``x`` (NaN on hardware).

    Raises
    ------
    hapticrig.sim.SimulationError
        If the loop stopped early (the message names tick and value).
    ScriptedUserOnHardware
        A ``scene`` for a real device.
    RuntimeError
        A real device's loop ended on an error (the loop's message).
    """
    uri = device_uri(device)
    if not uri.startswith("sim://"):
        if scene:
            raise scripted_user_refusal(uri)
        split_model(uri)  # a malformed fragment is reported before the device is touched
        return run_device_trial(
            uri, K=K, B=B, f0=f0, n=n, duration_s=duration_s, impulse_Ns=impulse_Ns
        )
    if current_settings().simulated_via_loop:
        return run_device_trial(
            with_query(uri, scene or {}),
            K=K,
            B=B,
            f0=f0,
            n=n,
            duration_s=duration_s,
            impulse_Ns=impulse_Ns,
        )
    model = device_model(uri)
    law = SpringDamperLaw(
        K=float(K), B=float(B), f0=float(f0 or 0.0), n=int(n), k=0, T=float(model.T)
    )
    r = simulate(with_query(uri, scene or {}), law, duration_s, impulse_Ns=impulse_Ns)
    return Record(r.t, r.x_hat, r.F_a, r.x)
