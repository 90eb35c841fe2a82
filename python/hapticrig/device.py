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

:class:`DeviceSpec` is the one place a device's text is read: the URI the
loop opens, the ``#model=`` fragment naming the model the predictions use,
whether the device is simulated (it alone has scripted users, an initial
state and κ, as query keys), and the model resolution. The commands and the
experiments take it from here and never look at a URI's scheme themselves.
"""

from __future__ import annotations

import functools
import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from urllib.parse import quote

from ._core import (
    Device,
    DeviceInfo,
    DeviceModel,
    DeviceSample,
    IoStatus,
    LifecycleState,
    SimDevice,
    registered_transports,
)
from ._core import open_device as _open_device
from .model import calibration_dir as _calibration_dir
from .model import load_model as _load_model

__all__ = [
    "Device",
    "DeviceInfo",
    "DeviceSample",
    "DeviceSpec",
    "IoStatus",
    "LifecycleState",
    "SimDevice",
    "SimulatorOnly",
    "device_model",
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
        [m/s], ``event_substeps``, ``event_tolerance`` [s], ``force_resolution``
        [N] (force per command unit: the plant receives whole units of it, as
        from a rig's link; 0, the default, applies the force as given).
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


class SimulatorOnly(ValueError):
    """Something only a simulated device has (query keys, κ) was asked of a real one."""


@dataclass(frozen=True)
class DeviceSpec:
    """Which device, and which model of it: the one place a device URI is read.

    A spec is a device URI (what the loop opens) and, optionally, the model
    the predictions use, named in its fragment: ``hid://1209:4852/SN#model=FILE``.
    :meth:`parse` also accepts a model file or shipped model name, which is
    simulated (``sim://FILE.json``, ``sim://phantom``). The commands and the
    experiments take every device-dependent decision from a spec's
    attributes (:attr:`simulated`, :meth:`model`, :meth:`with_keys`), never
    from the URI text.

    Attributes
    ----------
    uri : str
        The device URI without the fragment, query keys included; this is
        what :func:`hapticrig.run_law` opens (the spec itself may be given
        there: it has a ``uri`` attribute).
    model_ref : str or None
        The ``#model=`` fragment: a model file or shipped model name [the
        identified model]; None when the device's own model is meant (a
        simulated device's, which a real device does not have).
    """

    uri: str
    model_ref: str | None = None

    def __post_init__(self) -> None:
        if "#" in self.uri:
            raise ValueError(
                f"DeviceSpec uri {self.uri!r} holds a fragment; use DeviceSpec.parse(text) "
                "to read '#model=' or give model_ref separately"
            )
        if "://" not in self.uri:
            raise ValueError(
                f"DeviceSpec uri {self.uri!r} has no scheme; give 'sim://NAME', 'hid://...', "
                "'usb://...' or use DeviceSpec.parse for a model file or name"
            )

    @classmethod
    def parse(
        cls, device: str | os.PathLike[str] | DeviceSpec, *, model: str | None = None
    ) -> DeviceSpec:
        """Read ``URI[#model=SPEC]``, a model file or a shipped model name.

        Parameters
        ----------
        device : str, path-like or DeviceSpec
            ``sim://phantom?td=0.005``, ``hid://1209:4852/SN#model=m.json``,
            ``calibration/x/model.json`` or ``phantom``; a DeviceSpec is returned
            as is (with ``model`` applied).
        model : str, optional
            Model file or name overriding the fragment (``validate --model``).

        Raises
        ------
        ValueError
            A fragment other than ``#model=SPEC``; the message shows the form.
        """
        if isinstance(device, DeviceSpec):
            return device if model is None else device.with_model(model)
        text = os.fspath(device)
        if not text:
            raise ValueError(
                "empty device: give a URI (sim://phantom, hid://VID:PID/SERIAL) or a model file"
            )
        uri, sep, fragment = text.partition("#")
        ref: str | None = None
        if sep:
            key, eq, value = fragment.partition("=")
            if key != "model" or not eq or not value:
                raise ValueError(
                    f"device fragment {fragment!r} is not understood: name the device's model "
                    f"as '{uri}#model=FILE.json' (or a shipped model name)"
                )
            ref = value
        if "://" not in uri:
            path = Path(uri)
            uri = "sim://" + (
                str(path.resolve()) if path.suffix == ".json" or path.is_file() else uri
            )
        return cls(uri, model if model is not None else ref)

    @property
    def scheme(self) -> str:
        """The URI's scheme (``sim``, ``hid``, ``usb``)."""
        return self.uri.partition("://")[0]

    @property
    def simulated(self) -> bool:
        """True for the simulated device (it has a true model, κ and scripted users)."""
        return self.scheme == "sim"

    @property
    def text(self) -> str:
        """The spec as one string, ``URI[#model=REF]`` (what :meth:`parse` reads)."""
        return self.uri if self.model_ref is None else f"{self.uri}#model={self.model_ref}"

    def __str__(self) -> str:
        return self.text

    def with_model(self, model_ref: str | os.PathLike[str] | None) -> DeviceSpec:
        """This device with another model for the predictions (``#model=``)."""
        return DeviceSpec(self.uri, None if model_ref is None else os.fspath(model_ref))

    def with_keys(self, keys: Mapping[str, float], *, what: str = "query keys") -> DeviceSpec:
        """The simulated device with ``key=value`` items appended to its query.

        Parameters
        ----------
        keys : mapping of str to float
            sim:// query keys (SI units, see :func:`open_device`).
        what : str
            What the keys are, for the refusal on a real device.

        Raises
        ------
        SimulatorOnly
            The device is not simulated and ``keys`` is not empty.
        """
        if not keys:
            return self
        if not self.simulated:
            raise SimulatorOnly(
                f"{what} ({', '.join(keys)}) set elements of the simulated device; "
                f"{self.uri!r} is a real device"
            )
        items = "&".join(f"{quote(k)}={float(v)!r}" for k, v in keys.items())
        return DeviceSpec(self.uri + ("&" if "?" in self.uri else "?") + items, self.model_ref)

    def model(self) -> DeviceModel:
        """The model the predictions use.

        The ``#model=`` fragment's if given; otherwise a simulated device's
        own (query overrides applied).

        Raises
        ------
        ValueError
            A real device without a fragment: the message says how to name it.
        """
        if self.model_ref is not None:
            return _load_model(self.model_ref)
        if not self.simulated:
            raise ValueError(
                f"device {self.uri!r} is not simulated and reports no model; the experiments "
                "need its model (m, b, c, delta, T, td) for the predictions: give it as "
                f"'{self.uri}#model=FILE.json' (hapticrig validate --model FILE)"
            )
        return _simulated(self.uri)[0]

    def kappa(self) -> float:
        """Encoder initialization κ of the simulated device.

        Raises
        ------
        SimulatorOnly
            For a real device (κ only places the simulator's scripted users).
        """
        if not self.simulated:
            raise SimulatorOnly(
                f"encoder initialization kappa is known only for a simulated device; "
                f"{self.uri!r} is a real device"
            )
        return _simulated(self.uri)[1]


@functools.lru_cache(maxsize=64)
def _simulated(uri: str) -> tuple[DeviceModel, float]:
    dev = open_device(uri)
    try:
        if not isinstance(dev, SimDevice):  # a registered transport named "sim" would be odd
            raise ValueError(f"device {uri!r} did not open as the simulated device")
        return dev.model, float(dev.kappa)
    finally:
        dev.shutdown()


def device_model(device: str | os.PathLike[str] | DeviceSpec) -> DeviceModel:
    """The model of ``device`` the predictions use: ``DeviceSpec.parse(device).model()``."""
    return DeviceSpec.parse(device).model()
