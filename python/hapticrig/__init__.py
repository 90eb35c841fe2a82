"""hapticrig: identify an impedance-type haptic device, predict its safe
virtual stiffness and damping, and validate the prediction on the device.

Typical use::

    import hapticrig as hr

    model = hr.load_model("example")                 # Section III-E display
    hr.stiffest(model, grid="paper").regions["B1"]   # Table I: ~1063 N/m
    law = hr.SpringDamperLaw(K=500.0, B=2.0, f0=50.0, n=2, k=3, T=model.T)
    run = hr.simulate("sim://example", law, duration_s=1.0, impulse_Ns=0.01)
    # the same law on the real-time loop of any device, with the safety monitor and a log
    loop = hr.run_law("sim://example", law, hr.LoopOptions(duration_s=1.0),
                      excitation=hr.ForcePulse.from_impulse(impulse_Ns=0.01))
"""

from __future__ import annotations

from pkgutil import extend_path

# A developer build puts _core in BUILD/python/hapticrig; this lets
# PYTHONPATH=python:BUILD/python find it. A wheel has one directory: no-op.
__path__ = extend_path(__path__, __name__)

from . import analysis, experiments  # noqa: E402
from ._core import DeviceModel  # noqa: E402
from .analysis import (  # noqa: E402
    classify,
    describing_function,
    lti_q,
    spring_damper_q,
    stiffest,
    uncoupled_k_max,
)
from .control import ControlLaw, LtiLaw, SpringDamperLaw, VirtualWall  # noqa: E402
from .demo import run_demo  # noqa: E402
from .device import DeviceSpec, SimDevice, device_model, open_device  # noqa: E402
from .envelope import (  # noqa: E402
    GainsOutsideEnvelope,
    build_envelope,
    check_gains,
    load_envelope,
)
from .identify import IdentificationReport, identify  # noqa: E402
from .logfile import info as log_info  # noqa: E402
from .logfile import load as load_log  # noqa: E402
from .loop import (  # noqa: E402
    ForcePulse,
    InstabilityOptions,
    LoopOptions,
    LoopRun,
    LoopSummary,
    RealtimeOptions,
    SafetyOptions,
    run_law,
)
from .model import calibration_dir, load_model, model_names  # noqa: E402
from .scene import Scene, load_scene  # noqa: E402
from .scene_run import plan_scene, run_scene  # noqa: E402
from .sim import HumanCoupling, SimulationError, SimulationResult, simulate  # noqa: E402
from .version import __version__  # noqa: E402

__all__ = [
    "__version__",
    "ControlLaw",
    "DeviceModel",
    "DeviceSpec",
    "ForcePulse",
    "GainsOutsideEnvelope",
    "HumanCoupling",
    "IdentificationReport",
    "InstabilityOptions",
    "LoopOptions",
    "LoopRun",
    "LoopSummary",
    "LtiLaw",
    "RealtimeOptions",
    "SafetyOptions",
    "Scene",
    "SimDevice",
    "SimulationError",
    "SimulationResult",
    "SpringDamperLaw",
    "VirtualWall",
    "analysis",
    "build_envelope",
    "calibration_dir",
    "check_gains",
    "classify",
    "describing_function",
    "device_model",
    "experiments",
    "identify",
    "load_envelope",
    "load_log",
    "load_model",
    "load_scene",
    "log_info",
    "lti_q",
    "model_names",
    "open_device",
    "plan_scene",
    "run_demo",
    "run_law",
    "run_scene",
    "simulate",
    "spring_damper_q",
    "stiffest",
    "uncoupled_k_max",
]
