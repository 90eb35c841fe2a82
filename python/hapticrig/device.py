"""Devices behind one interface: open by URI, drive through the lifecycle.

A device is ``unconfigured`` when opened; ``configure()`` makes it
``inactive`` (it may be read), ``activate()`` makes it ``active`` (it accepts
force). ``read()`` returns ``(IoStatus, DeviceSample)`` and ``write(F)`` an
:class:`IoStatus`; neither raises.

URIs: ``sim://phantom``, ``sim://example``, ``sim://FILE.json`` (a device
model simulated), with query overrides such as
``sim://phantom?m=0.12&b=0.2&c=0.05&delta=1.5e-3&td=0.005&kappa=0.5``; a bare
model name or file is simulated too. Other schemes (``hid://``, ``usb://``)
are available when their transport is built and registered.
"""

from __future__ import annotations

import os

from ._core import (
    Device,
    DeviceInfo,
    DeviceSample,
    IoStatus,
    LifecycleState,
    SimDevice,
    registered_transports,
)
from ._core import open_device as _open_device
from .model import calibration_dir as _calibration_dir

__all__ = [
    "Device",
    "DeviceInfo",
    "DeviceSample",
    "IoStatus",
    "LifecycleState",
    "SimDevice",
    "open_device",
    "registered_transports",
]


def open_device(uri: str, *, calibration_dir: str | os.PathLike[str] | None = None) -> Device:
    """Open the device named by ``uri`` (it is returned unconfigured).

    Parameters
    ----------
    uri : str
        ``sim://NAME``, ``sim://FILE.json``, ``sim://NAME?key=value&...`` or a
        registered transport's URI. Query keys of ``sim://`` (SI units):
        ``m`` [kg], ``b`` [Ns/m], ``c`` [N], ``delta`` [m], ``T`` [s], ``td``
        [s], ``max_force`` [N], ``kappa``, ``m_h`` [kg], ``b_h`` [Ns/m],
        ``k_h`` [N/m], ``x_hand`` [m], ``F_ext`` [N], ``x0`` [m], ``v0``
        [m/s], ``event_substeps``, ``event_tolerance`` [s].
    calibration_dir : path, optional
        Where shipped model names are looked up; default
        :func:`hapticrig.calibration_dir`.

    Returns
    -------
    Device
        A :class:`SimDevice` for ``sim://``.

    Raises
    ------
    ValueError
        Unknown scheme, unknown query key or bad value; the message names it.
    """
    root = _calibration_dir() if calibration_dir is None else calibration_dir
    return _open_device(uri, os.fspath(root))
