"""Validation experiments of Section VI, run on a device by URI.

Each experiment is "configure law, apply excitation, run N ticks, analyse the
recorded trajectory", and reports what it measured beside what the analysis
predicts:

* :func:`measure_uncoupled_k_max` -- the uncoupled stability ramp (VI-A):
  impulse, envelope-growth detector, coarse ramp then bisection; reported
  against Inequality (21) and the friction-corrected boundary at the
  impulse's amplitude (:func:`friction_corrected_boundary`).
* :func:`run_uncoupled_limit_cycle` / :func:`find_uncoupled_onset` -- uncoupled
  quantization limit cycles (VI-B) against (53) and Eq. (27).
* :func:`run_malicious_touch` / :func:`find_malicious_onset` -- the
  malicious touch (VI-B) with a :class:`PrimedUser` (worst case, on the
  back-and-forth orbit) or a :class:`HumanLikePress`, against (52).

One trial ("configure law, apply excitation, run N ticks") is
:func:`run_spring_damper` in :mod:`hapticrig.experiments.trials`; the
detectors are in :mod:`hapticrig.experiments.detectors`, figures like the
paper's Figs. 20 and 21 in :mod:`hapticrig.experiments.plotting`.
"""

from __future__ import annotations

from .detectors import (
    EnvelopeGrowth,
    SustainedOscillation,
    detect_envelope_growth,
    detect_sustained_oscillation,
    dominant_frequency,
    half_cycle_peaks,
)
from .device_trials import (
    DeviceRecord,
    DeviceTrialSettings,
    ScriptedUserOnHardware,
    device_trial_settings,
    record_malicious_touch,
    run_device_trial,
)
from .impulse_amplitude import (
    BoundaryMode,
    FrictionBoundary,
    boundary_mode,
    friction_corrected_boundary,
)
from .limit_cycles import (
    LimitCycleOptions,
    LimitCycleResult,
    OnsetResult,
    find_uncoupled_onset,
    run_uncoupled_limit_cycle,
    settle_time_s,
)
from .malicious import (
    HumanLikePress,
    MaliciousOnsetResult,
    MaliciousTouchOptions,
    MaliciousTouchResult,
    PrimedUser,
    find_malicious_onset,
    human_like_scripts,
    run_malicious_touch,
)
from .stability_ramp import (
    StabilityRampOptions,
    StabilityRampResult,
    StabilityTrial,
    measure_uncoupled_k_max,
)
from .trials import Record, device_model, device_uri, run_spring_damper

__all__ = [
    "DeviceRecord",
    "DeviceTrialSettings",
    "ScriptedUserOnHardware",
    "device_trial_settings",
    "record_malicious_touch",
    "run_device_trial",
    "BoundaryMode",
    "EnvelopeGrowth",
    "FrictionBoundary",
    "HumanLikePress",
    "LimitCycleOptions",
    "LimitCycleResult",
    "MaliciousOnsetResult",
    "MaliciousTouchOptions",
    "MaliciousTouchResult",
    "OnsetResult",
    "PrimedUser",
    "Record",
    "StabilityRampOptions",
    "StabilityRampResult",
    "StabilityTrial",
    "SustainedOscillation",
    "boundary_mode",
    "detect_envelope_growth",
    "detect_sustained_oscillation",
    "device_model",
    "device_uri",
    "dominant_frequency",
    "find_malicious_onset",
    "find_uncoupled_onset",
    "friction_corrected_boundary",
    "half_cycle_peaks",
    "human_like_scripts",
    "measure_uncoupled_k_max",
    "run_malicious_touch",
    "run_spring_damper",
    "run_uncoupled_limit_cycle",
    "settle_time_s",
]
