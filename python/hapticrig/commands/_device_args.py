"""Shared CLI arguments: which device model a command works on.

``--device`` is read by the device layer (:class:`hapticrig.device.DeviceSpec`),
so a model file, a shipped name, a ``sim://`` URI with query overrides or a
rig's URI with ``#model=FILE`` all name a model the same way everywhere.
"""

from __future__ import annotations

import argparse

from .._core import DeviceModel
from ..device import DeviceSpec

__all__ = ["add_model_arguments", "model_from_args"]

_FIELDS = (
    ("m", "mass m [kg]"),
    ("b", "viscous damping b [Ns/m]"),
    ("c", "Coulomb friction c [N]"),
    ("delta", "encoder quantization [m]"),
    ("T", "sample period [s]"),
    ("td", "delay [s]"),
)


def add_model_arguments(parser: argparse.ArgumentParser, default: str = "phantom") -> None:
    """Add ``--device FILE|NAME`` and per-parameter overrides ``--m --b ...``."""
    group = parser.add_argument_group("device model")
    group.add_argument(
        "--device",
        default=None,
        help="model file, shipped name (example, phantom), sim:// URI or a rig's "
        f"URI#model=FILE; default {default}",
    )
    for name, doc in _FIELDS:
        group.add_argument(
            f"--{name}", type=float, default=None, help=f"{doc} (overrides the file)"
        )
    parser.set_defaults(_default_device=default)


def model_from_args(args: argparse.Namespace) -> DeviceModel:
    """The model named by ``--device`` with any ``--m ...`` overrides applied.

    Without ``--device``, all six parameters given as flags define the model;
    otherwise the default shipped model is the base.
    """
    given = {name: getattr(args, name) for name, _ in _FIELDS if getattr(args, name) is not None}
    if args.device is None and len(given) == len(_FIELDS):
        return DeviceModel(name="cli", **given)
    base = DeviceSpec.parse(args.device or args._default_device).model()
    if not given:
        return base
    data = base.to_dict()
    keys = {
        "m": "m_kg",
        "b": "b_Ns_per_m",
        "c": "c_N",
        "delta": "delta_m",
        "T": "T_s",
        "td": "td_s",
    }
    for name, value in given.items():
        data[keys[name]] = value
    return DeviceModel.from_dict(data, source="command-line overrides")
