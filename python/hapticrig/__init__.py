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

import importlib  # noqa: E402
from typing import TYPE_CHECKING, Any  # noqa: E402

from .version import __version__  # noqa: E402

# Names are imported on first use (PEP 562), so ``hapticrig --help`` and a one-
# configuration ``classify`` do not pay for scipy.signal, matplotlib and the
# experiments they do not touch.
_LAZY = {
    "DeviceModel": "._core",
    "classify": ".analysis",
    "describing_function": ".analysis",
    "lti_q": ".analysis",
    "spring_damper_q": ".analysis",
    "stiffest": ".analysis",
    "uncoupled_k_max": ".analysis",
    "ControlLaw": ".control",
    "LtiLaw": ".control",
    "SpringDamperLaw": ".control",
    "VirtualWall": ".control",
    "run_demo": ".demo",
    "DeviceSpec": ".device",
    "SimDevice": ".device",
    "device_model": ".device",
    "open_device": ".device",
    "GainsOutsideEnvelope": ".envelope",
    "build_envelope": ".envelope",
    "check_gains": ".envelope",
    "load_envelope": ".envelope",
    "framework_limits": ".gains_formats",
    "write_gains": ".gains_formats",
    "IdentificationReport": ".identify",
    "identify": ".identify",
    "LiveStream": ".live",
    "ForcePulse": ".loop",
    "InstabilityOptions": ".loop",
    "LoopOptions": ".loop",
    "LoopRun": ".loop",
    "LoopSummary": ".loop",
    "RealtimeOptions": ".loop",
    "SafetyOptions": ".loop",
    "run_law": ".loop",
    "calibration_dir": ".model",
    "load_model": ".model",
    "model_names": ".model",
    "assess_elements": ".plant_relevance",
    "Scene": ".scene",
    "load_scene": ".scene",
    "plan_scene": ".scene_run",
    "run_scene": ".scene_run",
    "HumanCoupling": ".sim",
    "SimulationError": ".sim",
    "SimulationResult": ".sim",
    "simulate": ".sim",
}
_RENAMED = {"log_info": (".logfile", "info"), "load_log": (".logfile", "load")}
_SUBPACKAGES = ("analysis", "experiments")


def __getattr__(name: str) -> Any:
    if name in _SUBPACKAGES:
        return importlib.import_module(f".{name}", __name__)
    if name in _LAZY:
        value = getattr(importlib.import_module(_LAZY[name], __name__), name)
    elif name in _RENAMED:
        mod, attr = _RENAMED[name]
        value = getattr(importlib.import_module(mod, __name__), attr)
    else:
        raise AttributeError(f"module 'hapticrig' has no attribute {name!r}")
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))


if TYPE_CHECKING:  # for type checkers and IDEs: the eager imports
    from . import analysis, experiments  # noqa: F401
    from ._core import (  # noqa: F401
        DeviceModel,
    )
    from .analysis import (  # noqa: F401
        classify,
        describing_function,
        lti_q,
        spring_damper_q,
        stiffest,
        uncoupled_k_max,
    )
    from .control import (  # noqa: F401
        ControlLaw,
        LtiLaw,
        SpringDamperLaw,
        VirtualWall,
    )
    from .demo import (  # noqa: F401
        run_demo,
    )
    from .device import (  # noqa: F401
        DeviceSpec,
        SimDevice,
        device_model,
        open_device,
    )
    from .envelope import (  # noqa: F401
        GainsOutsideEnvelope,
        build_envelope,
        check_gains,
        load_envelope,
    )
    from .gains_formats import (  # noqa: F401
        framework_limits,
        write_gains,
    )
    from .identify import (  # noqa: F401
        IdentificationReport,
        identify,
    )
    from .live import (  # noqa: F401
        LiveStream,
    )
    from .logfile import info as log_info  # noqa: F401
    from .logfile import load as load_log  # noqa: F401
    from .loop import (  # noqa: F401
        ForcePulse,
        InstabilityOptions,
        LoopOptions,
        LoopRun,
        LoopSummary,
        RealtimeOptions,
        SafetyOptions,
        run_law,
    )
    from .model import (  # noqa: F401
        calibration_dir,
        load_model,
        model_names,
    )
    from .plant_relevance import (  # noqa: F401
        assess_elements,
    )
    from .scene import (  # noqa: F401
        Scene,
        load_scene,
    )
    from .scene_run import (  # noqa: F401
        plan_scene,
        run_scene,
    )
    from .sim import (  # noqa: F401
        HumanCoupling,
        SimulationError,
        SimulationResult,
        simulate,
    )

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
    "LiveStream",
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
    "assess_elements",
    "build_envelope",
    "calibration_dir",
    "check_gains",
    "classify",
    "describing_function",
    "device_model",
    "experiments",
    "framework_limits",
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
    "write_gains",
]
