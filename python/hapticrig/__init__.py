"""hapticrig: identify an impedance-type haptic device, predict its safe
virtual stiffness and damping, and validate the prediction on the device.

Typical use::

    import hapticrig as hr
    model = hr.load_model("phantom")
"""

from __future__ import annotations

from pkgutil import extend_path

# A developer build puts _core in BUILD/python/hapticrig; this lets
# PYTHONPATH=python:BUILD/python find it. A wheel has one directory: no-op.
__path__ = extend_path(__path__, __name__)

from ._core import DeviceModel
from .model import calibration_dir, load_model, model_names

__all__ = ["DeviceModel", "calibration_dir", "load_model", "model_names"]
__version__ = "0.1.0"
