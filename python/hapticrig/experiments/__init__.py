"""Validation experiments of Section VI, run on a device by URI or DeviceSpec.

Each experiment is "configure law, apply excitation, run N ticks, analyse the
recorded trajectory", and reports what it measured beside what the analysis
predicts. Every experiment is defined once in the registry
(:data:`EXPERIMENTS`, :mod:`hapticrig.experiments.registry`), which
``hapticrig validate``, scenes, the demo and the report read:

* ``stability`` -- :func:`measure_uncoupled_k_max`, the uncoupled stability
  ramp (VI-A) against Inequality (21) and the friction-corrected boundary
  at the impulse's amplitude (:func:`friction_corrected_boundary`);
* ``uncoupled-limit-cycle`` -- :func:`run_uncoupled_limit_cycle` /
  :func:`find_uncoupled_onset` over :func:`onset_grid` (VI-B), against (53)
  and Eq. (27);
* ``malicious-touch`` -- :func:`run_malicious_touch` /
  :func:`find_malicious_onset` with a :class:`PrimedUser` or a
  :class:`HumanLikePress` (simulated), or :func:`record_malicious_touch`
  (a rig), against (52);
* ``impulse-run`` -- :func:`run_with_impulses`, fixed gains kicked every few seconds;
* ``run`` -- the law for a while.

One trial is :func:`run_trial` in :mod:`hapticrig.experiments.trials`
(:func:`hapticrig.run_law`: the same loop, safety monitor, force-pulse
impulse and log on every device); the law families are :class:`LawSpec`;
the detectors are in :mod:`hapticrig.experiments.detectors`, figures like
the paper's Figs. 20 and 21 in :mod:`hapticrig.experiments.plotting`.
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
from .impulse_amplitude import (
    BoundaryMode,
    FrictionBoundary,
    boundary_mode,
    friction_corrected_boundary,
)
from .impulse_run import ImpulseRunOptions, ImpulseRunResult, KickedLaw, run_with_impulses
from .laws import LAW_KINDS, LawSpec
from .limit_cycles import (
    LimitCycleOptions,
    LimitCycleResult,
    OnsetResult,
    find_uncoupled_onset,
    onset_grid,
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
    record_malicious_touch,
    run_malicious_touch,
)
from .registry import (
    EXPERIMENTS,
    Column,
    Experiment,
    MaliciousExperimentOptions,
    RunOptions,
    RunResult,
    Setting,
    experiment,
    format_table,
)
from .stability_ramp import (
    StabilityRampOptions,
    StabilityRampResult,
    StabilityTrial,
    measure_uncoupled_k_max,
)
from .trials import (
    EXCITATIONS,
    Impulse,
    InitialVelocity,
    Record,
    ScriptedUserOnHardware,
    TrialSettings,
    current_settings,
    device_model,
    impulse_excitation,
    run_at_gains,
    run_trial,
    trial_settings,
)

__all__ = [
    "EXCITATIONS",
    "EXPERIMENTS",
    "LAW_KINDS",
    "BoundaryMode",
    "Column",
    "EnvelopeGrowth",
    "Experiment",
    "FrictionBoundary",
    "HumanLikePress",
    "Impulse",
    "ImpulseRunOptions",
    "ImpulseRunResult",
    "InitialVelocity",
    "KickedLaw",
    "LawSpec",
    "LimitCycleOptions",
    "LimitCycleResult",
    "MaliciousExperimentOptions",
    "MaliciousOnsetResult",
    "MaliciousTouchOptions",
    "MaliciousTouchResult",
    "OnsetResult",
    "PrimedUser",
    "Record",
    "RunOptions",
    "RunResult",
    "ScriptedUserOnHardware",
    "Setting",
    "StabilityRampOptions",
    "StabilityRampResult",
    "StabilityTrial",
    "SustainedOscillation",
    "TrialSettings",
    "boundary_mode",
    "current_settings",
    "detect_envelope_growth",
    "detect_sustained_oscillation",
    "device_model",
    "dominant_frequency",
    "experiment",
    "find_malicious_onset",
    "find_uncoupled_onset",
    "format_table",
    "friction_corrected_boundary",
    "half_cycle_peaks",
    "human_like_scripts",
    "impulse_excitation",
    "measure_uncoupled_k_max",
    "onset_grid",
    "record_malicious_touch",
    "run_malicious_touch",
    "run_at_gains",
    "run_trial",
    "run_uncoupled_limit_cycle",
    "run_with_impulses",
    "settle_time_s",
    "trial_settings",
]
