"""Device identification: excite a device, pick the structure, fit it per trial, summarise.

The fit itself is C++ (Ceres, :func:`hapticrig._core.fit_record`): a
multiple-shooting output-error fit of

    m x'' + b x' + c sgn(x') = F(t - t_d)

to each excitation trial, with Coulomb friction smoothed to c tanh(v/eps) and
either an l2 objective or an l1 objective (SoftLOne loss, continued to a small
scale). This module runs the trials through the device interface, fits every
trial with each objective, and reports the mean and standard deviation over
the trials (the convention of the paper's Table IV), per-fit uncertainties and
diagnostics, and a held-out error (each trial's model predicting the next
trial).

Structure (issue 14). Before the per-trial fits, :func:`identify` chooses
which plant elements beyond the rigid mass the data supports (amplifier lag,
structural mode, stiction) with :func:`hapticrig._core.select_structure`:
forward selection judged on a held-out trial (trial 1 fitted, trial 2
scored: held-out dBIC >= 10 and >= 10 % lower residual sum of squares, the
element's parameters inside their ranges; see
``cpp/include/hapticrig/sysid/select_structure.h``). Every trial is then
fitted with the chosen structure, and the report gives, per objective, the
mean and standard deviation over trials of each element parameter
(``mode_f_hz``, ``mode_zeta``, ``mode_mass_ratio``, ``amp_bw_hz``,
``c_static``), why each element was kept or dropped, and the residual
spectrum's peaks (a resonance the structure leaves unexplained).
Every trial (and every rest between trials) is played by the
real-time loop with an open-loop excitation law; with ``log_dir`` each trial
is logged to ``log_dir/trial_NN.hrlog`` (rests to ``rest_NN.hrlog``) and the
fit reads the trial's record back from that log (:func:`hapticrig.logfile.load`
reads the same files). :meth:`IdentificationReport.model` turns one objective's result into
the :class:`hapticrig.DeviceModel` written to ``calibration/NAME/model.json``.

Example::

    from hapticrig.identify import identify
    report = identify("sim://phantom", trials=10, objective="both")
    print(report.table())
    report.model("l2", name="phantom").save("calibration/phantom/model.json")
"""

from __future__ import annotations

import datetime as _dt
import math
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np

from ._core import (
    DeviceModel,
    ExcitationOptions,
    FitOptions,
    FitResult,
    IdentificationRecord,
    SelectionOptions,
    StructureSelection,
    evaluate_on_record,
    fit_record,
    run_excitation,
    select_structure,
)
from .device import open_device
from .jsonsafe import json_safe
from .model import calibration_dir
from .version import __version__

__all__ = [
    "IdentificationReport",
    "ObjectiveResult",
    "ParameterStats",
    "UnusableFit",
    "fit_trials",
    "identify",
    "make_excitation_options",
    "make_fit_options",
    "model_uncertainty",
]

OBJECTIVES = ("l2", "l1")

#: Element parameters reported per objective: name -> (element, FitResult.elements attribute).
ELEMENT_PARAMETERS = {
    "mode_f_hz": ("mode", "mode_f_hz"),
    "mode_zeta": ("mode", "mode_zeta"),
    "mode_mass_ratio": ("mode", "mode_mass_ratio"),
    "amp_bw_hz": ("amp_lag", "amp_bw_hz"),
    "c_static": ("stiction", "c_static"),
}


class UnusableFit(ValueError):
    """A fit's summary says its model must not be used (the message says why)."""


class ParameterStats(NamedTuple):
    """Mean and standard deviation (ddof = 1) over trials, SI units."""

    mean: float
    std: float


@dataclass
class ObjectiveResult:
    """One objective's fits over all trials.

    Attributes
    ----------
    objective : str
        ``"l2"`` or ``"l1"``.
    fits : list of FitResult
        One per trial (estimate, uncertainties, diagnostics, summary).
    m, b, c, td : ParameterStats
        Mean and sigma over trials of m [kg], b [Ns/m], c [N], td [s].
    held_out_fit_percent, held_out_rms_counts : float
        Mean over trials of the fit % and residual RMS [counts] of trial i's
        model on trial i+1 (cyclic), which it was not fitted to.
    structure : list of str
        The plant elements fitted (``[]``: rigid).
    elements : dict of str to ParameterStats
        Mean and sigma over trials of each element parameter of
        :data:`ELEMENT_PARAMETERS` (mode_f_hz [Hz], mode_zeta, mode_mass_ratio,
        amp_bw_hz [Hz], c_static [N]); NaN for elements not in the structure.
    """

    objective: str
    fits: list[FitResult]
    m: ParameterStats
    b: ParameterStats
    c: ParameterStats
    td: ParameterStats
    held_out_fit_percent: float
    held_out_rms_counts: float
    structure: list[str] = field(default_factory=list)
    elements: dict[str, ParameterStats] = field(default_factory=dict)

    def warnings(self) -> list[str]:
        """Distinct warnings of all trials' fits, each with the trials it occurred in."""
        seen: dict[str, list[int]] = {}
        for i, fit in enumerate(self.fits):
            for w in fit.summary.warnings:
                seen.setdefault(w, []).append(i + 1)
        return [f"{w} (trial {', '.join(map(str, t))})" for w, t in seen.items()]


@dataclass
class IdentificationReport:
    """Everything an identification run produced.

    Attributes
    ----------
    results : dict
        ``{"l2": ObjectiveResult, "l1": ObjectiveResult}`` for the objectives run.
    records : list of IdentificationRecord
        The excitation trials.
    device_info : dict
        What the device said about itself (uri, name, counts_per_m, ...).
    excitation : dict
        Excitation settings used.
    fit_settings : dict
        Fit settings used.
    fit_seconds : float
        Wall time of all fits [s] (excluding the excitation).
    log_paths : list of str
        The trial logs, one per trial (empty when the run was not logged).
    selection : StructureSelection or None
        How the structure was chosen (None when it was given).
    """

    results: dict[str, ObjectiveResult]
    records: list[IdentificationRecord]
    device_info: dict[str, Any]
    excitation: dict[str, Any]
    fit_settings: dict[str, Any]
    fit_seconds: float
    log_paths: list[str] = field(default_factory=list)
    selection: StructureSelection | None = None
    date: str = field(
        default_factory=lambda: _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")
    )

    @property
    def structure(self) -> list[str]:
        """The plant elements kept (``[]``: the rigid model)."""
        return next(iter(self.results.values())).structure if self.results else []

    def structure_report(self) -> str:
        """Which elements were kept and why, the criterion, coverage and warnings."""
        name = "+".join(self.structure) or "rigid"
        out = [f"structure: {name}"]
        sel = self.selection
        if sel is None:
            out.append("  (given, not selected)")
            return "\n".join(out)
        out.append(f"  criterion: {sel.criterion}")
        out += [f"  {r}" for r in sel.reasons]
        out.append(f"  coverage: {sel.coverage}")
        out += [f"  warning: {w}" for w in sel.warnings]
        return "\n".join(out)

    def table(self) -> str:
        """The Table IV layout: mean and sigma of m [g], b [Ns/m], c [N] per objective,
        then the element parameters of the structure kept."""
        lines = [
            f"{'Obj.':<5} {'m (g)':>15} {'b (Ns/m)':>17} {'c (N)':>17}",
            f"{'':<5} {'mean':>7} {'sigma':>7} {'mean':>8} {'sigma':>8} {'mean':>8} {'sigma':>8}",
        ]
        for name, r in self.results.items():
            lines.append(
                f"{name:<5} {1e3 * r.m.mean:7.2f} {1e3 * r.m.std:7.2f} "
                f"{r.b.mean:8.4f} {r.b.std:8.4f} {r.c.mean:8.4f} {r.c.std:8.4f}"
            )
        for name, r in self.results.items():
            for key, (element, _) in ELEMENT_PARAMETERS.items():
                if element in r.structure:
                    st = r.elements[key]
                    lines.append(f"{name:<5} {key:<16} {st.mean:10.4g} +- {st.std:.3g}")
        return "\n".join(lines)

    def details(self) -> str:
        """Per-objective diagnostics: uncertainties, residuals, held-out error, warnings."""
        out = []
        for name, r in self.results.items():
            f0 = r.fits[0]
            cov = np.array(
                [[f.std_covariance.m, f.std_covariance.b, f.std_covariance.c] for f in r.fits]
            )
            boot = np.array(
                [[f.std_bootstrap.m, f.std_bootstrap.b, f.std_bootstrap.c] for f in r.fits]
            )
            out.append(f"{name}:")
            out.append(
                "  per-fit 1 sigma, Ceres covariance ("
                + f0.covariance_note
                + "): "
                + _triple(np.nanmean(cov, axis=0) if np.isfinite(cov).any() else None)
            )
            if np.isfinite(boot).any():
                out.append(
                    f"  per-fit 1 sigma, segment bootstrap ({f0.bootstrap_resamples} resamples): "
                    + _triple(np.nanmean(boot, axis=0))
                )
            rms = np.mean([f.residual_rms_counts for f in r.fits])
            fitp = np.mean([f.fit_percent for f in r.fits])
            stuck = np.mean([f.stuck_fraction for f in r.fits])
            rho1 = np.mean(
                [f.residual_autocorrelation[0] for f in r.fits if len(f.residual_autocorrelation)]
            )
            cond = np.mean([f.correlation_condition_number for f in r.fits])
            its = [f.summary.iterations for f in r.fits]
            terms = sorted({f.summary.termination_type for f in r.fits})
            out.append(
                f"  residual RMS {rms:.3f} counts, fit {fitp:.3f} %, residual autocorrelation "
                f"(lag 1) {rho1:.2f}, stuck {100 * stuck:.1f} % of the time"
            )
            out.append(
                f"  correlation condition number {cond:.3g}, iterations {min(its)}..{max(its)}, "
                f"termination {', '.join(terms)}; segments of {f0.segment_length_samples} samples, "
                f"{f0.substeps} substeps, eps {f0.epsilon_m_s:.3g} m/s "
                f"(limit {f0.epsilon_limit_m_s:.3g} m/s)"
            )
            if name == "l1":
                change = max(f.l1_last_step_change for f in r.fits)
                out.append(
                    "  l1 by SoftLOne continuation: parameters moved at most "
                    f"{100 * change:.3g} % in the last scale step"
                )
            if r.td.mean > 0 or self.fit_settings.get("estimate_delay"):
                out.append(f"  delay td {1e3 * r.td.mean:.3f} +- {1e3 * r.td.std:.3f} ms")
            out.append(
                f"  held-out (trial i's model on trial i+1): fit {r.held_out_fit_percent:.3f} %, "
                f"RMS {r.held_out_rms_counts:.3f} counts"
            )
            for w in r.warnings():
                out.append(f"  warning: {w}")
        return "\n".join(out)

    def to_json(self) -> dict[str, Any]:
        """``{"l2": {"m": {"mean", "std"}, "b": .., "c": ..}, "l1": .., "fit_seconds": ..}``
        plus ``"td"`` per objective and a ``"diagnostics"`` block."""
        data: dict[str, Any] = {}
        diag: dict[str, Any] = {}
        for name, r in self.results.items():
            data[name] = {
                k: {"mean": getattr(r, k).mean, "std": getattr(r, k).std}
                for k in ("m", "b", "c", "td")
            }
            for key in ELEMENT_PARAMETERS:
                st = r.elements.get(key, ParameterStats(float("nan"), float("nan")))
                data[name][key] = {"mean": st.mean, "std": st.std}
            diag[name] = {
                "residual_rms_counts": [f.residual_rms_counts for f in r.fits],
                "fit_percent": [f.fit_percent for f in r.fits],
                "stuck_fraction": [f.stuck_fraction for f in r.fits],
                "iterations": [f.summary.iterations for f in r.fits],
                "termination": [f.summary.termination_type for f in r.fits],
                "std_covariance": [_params(f.std_covariance) for f in r.fits],
                "std_bootstrap": [_params(f.std_bootstrap) for f in r.fits],
                "covariance_note": r.fits[0].covariance_note,
                "correlation_condition_number": [f.correlation_condition_number for f in r.fits],
                "held_out_fit_percent": r.held_out_fit_percent,
                "held_out_rms_counts": r.held_out_rms_counts,
                "residual_peaks": [
                    [
                        {
                            "frequency_hz": p.frequency_hz,
                            "ratio": p.ratio,
                            "in_excited_band": p.in_excited_band,
                        }
                        for p in f.residual_spectrum.peaks
                    ]
                    for f in r.fits
                ],
                "warnings": r.warnings(),
            }
        data["structure"] = list(self.structure)
        data["structure_selection"] = _selection_json(self.selection)
        data["fit_seconds"] = self.fit_seconds
        data["diagnostics"] = diag
        return json_safe(data)

    def model(self, objective: str = "l2", *, name: str = "", description: str = "") -> DeviceModel:
        """The identified :class:`~hapticrig.DeviceModel` of one objective.

        m, b, c (and td when estimated) are the means over trials and their
        ``*_std`` the standard deviations over trials (Table IV convention).
        Delta, T and max_force come from the device; provenance records the
        date, device, excitation, fit settings and both objectives' tables.

        Raises
        ------
        KeyError
            If ``objective`` was not run.
        UnusableFit
            If any trial's fit summary says it is unusable.
        """
        r = self.results[objective]
        bad = [i + 1 for i, f in enumerate(r.fits) if not f.summary.usable]
        if bad:
            msgs = "; ".join(r.fits[i - 1].summary.message for i in bad)
            raise UnusableFit(f"{objective} fits of trials {bad} are unusable: {msgs}")
        rec = self.records[0]
        info = self.device_info
        td = r.td.mean if self.fit_settings.get("estimate_delay") else self.fit_settings["delay_s"]
        desc = description or (
            f"{info.get('name', 'device')}, identified ({objective}, {len(r.fits)} trials)"
        )
        provenance = {
            "date": self.date,
            "tool": "hapticrig identify",
            "version": __version__,
            "device": info,
            "excitation": self.excitation,
            "fit": {**self.fit_settings, "objective": objective},
            "table": self.to_json(),
            "uncertainty": "m_std, b_std, c_std: standard deviation over trials (Table IV)",
        }
        provenance["table"].pop("diagnostics", None)
        provenance["structure"] = {
            "elements": list(r.structure),
            "selection": _selection_json(self.selection),
        }
        kw: dict[str, Any] = {}
        stds: dict[str, float] = {}
        for key, (element, _) in ELEMENT_PARAMETERS.items():
            if element in r.structure:
                kw[key] = r.elements[key].mean
                if np.isfinite(r.elements[key].std):
                    stds[key] = r.elements[key].std
        model = DeviceModel(
            m=r.m.mean,
            b=r.b.mean,
            c=r.c.mean,
            delta=rec.delta,
            T=rec.period,
            td=_snap_delay(td, rec.period),
            max_force=float(info.get("max_force_N", 0.0) or 0.0),
            m_std=r.m.std,
            b_std=r.b.std,
            c_std=r.c.std,
            name=name,
            description=desc,
            provenance=provenance,
            **kw,
        )
        model.element_std = stds
        model.uncertainty = model_uncertainty(r, bool(self.fit_settings.get("estimate_delay")))
        return model


# -- the model file's "uncertainty" block (issue #13) -------------------------------------
_UNCERTAIN = (("m_kg", "m"), ("b_Ns_per_m", "b"), ("c_N", "c"), ("td_s", "td"))


def model_uncertainty(result: ObjectiveResult, estimate_delay: bool) -> dict[str, Any]:
    """The joint uncertainty of one objective's model (the mean over its trials).

    The model's parameters are the mean of ``N`` per-trial estimates, so their
    covariance is ``Sigma_single / N``, with ``Sigma_single`` the covariance of one
    trial's estimate. That is estimated twice, independently: from the spread of the
    trials (sample covariance, ``ddof = 1``; rank ``N - 1``) and from each fit's own
    uncertainty (the Ceres correlation scaled by the larger of the covariance and
    segment-bootstrap sigma of each parameter, averaged over fits). Few trials make
    the first unreliable and coloured residuals make the second optimistic, so the
    file records their **sum** (conservative, ``Sigma = (S_trials + mean Sigma_fit) / N``),
    and the trial estimates that regenerate the spread. Without the segment bootstrap
    (``hapticrig identify --bootstrap N``) the per-fit part is Ceres' white-residual
    covariance only, which short noisy records make optimistic: identify with the
    bootstrap on when the gains are to be built on this uncertainty.

    Parameters
    ----------
    result : ObjectiveResult
        The fits of one objective.
    estimate_delay : bool
        Whether t_d was estimated (then ``td_s`` is a parameter).

    Returns
    -------
    dict
        ``{"parameters", "mean", "std", "covariance", "method", "trials",
        "trial_estimates", "covariance_trials", "covariance_fits"}`` in SI units
        (covariances in the squared units of the parameters).
    """
    keys = _UNCERTAIN if estimate_delay else _UNCERTAIN[:3]
    d = len(keys)
    est = np.array([[float(getattr(f.estimate, a)) for _, a in keys] for f in result.fits])
    n_trials = est.shape[0]
    s_trials = np.cov(est, rowvar=False, ddof=1).reshape(d, d) if n_trials > 1 else np.zeros((d, d))
    fit_covs = []
    for f in result.fits:
        sd = []
        for _, a in keys:
            cands = [float(getattr(f.std_covariance, a)), float(getattr(f.std_bootstrap, a))]
            finite = [x for x in cands if math.isfinite(x)]
            sd.append(max(finite) if finite else 0.0)
        corr = np.asarray(f.correlation, dtype=float)
        if corr.ndim == 2 and corr.shape[0] == corr.shape[1] >= d:
            corr = corr[:d, :d]  # (m, b, c) of an (m, b, c, td) correlation
        if corr.shape != (d, d) or not np.all(np.isfinite(corr)):
            corr = np.eye(d)  # no covariance computed: sigmas without correlation
        sdv = np.asarray(sd)
        fit_covs.append(corr * np.outer(sdv, sdv))
    s_fits = np.mean(fit_covs, axis=0) if fit_covs else np.zeros((d, d))
    cov = (s_trials + s_fits) / n_trials
    cov = 0.5 * (cov + cov.T)
    return {
        "parameters": [k for k, _ in keys],
        "mean": [float(x) for x in est.mean(axis=0)],
        "std": [float(math.sqrt(max(cov[i, i], 0.0))) for i in range(d)],
        "covariance": [[float(x) for x in row] for row in cov],
        "method": "covariance of the mean of the trials: (trial-to-trial sample covariance "
        "+ mean per-fit covariance (Ceres correlation, max of covariance and bootstrap "
        "sigma)) / trials",
        "trials": int(n_trials),
        "bootstrap_resamples": int(min((f.bootstrap_resamples for f in result.fits), default=0)),
        "trial_estimates": [[float(x) for x in row] for row in est],
        "covariance_trials": [[float(x) for x in row] for row in s_trials],
        "covariance_fits": [[float(x) for x in row] for row in s_fits],
    }


def make_excitation_options(
    *,
    kind: str = "chirp",
    duration_s: float = 10.0,
    trials: int = 10,
    amplitude_N: float = 0.5,
    band_Hz: tuple[float, float] = (2.0, 20.0),
    rest_s: float = 1.0,
    force_noise_N: float = 0.0,
    position_range_m: float = 0.1,
    centring_stiffness_N_per_m: float = 2.0,
    max_force_N: float = 0.0,
    seed: int = 1,
    clock: str = "auto",
    watchdog_s: float = 0.1,
    high_band_amplitude_N: float = 2.0,
    high_band_Hz: tuple[float, float] = (20.0, 0.0),
    breakaway_cycles: int = 4,
    breakaway_cycle_s: float = 0.8,
    breakaway_dwell_s: float = 0.25,
    breakaway_ramp_N_per_s: float = 2.0,
    breakaway_peak_N: float = 0.8,
    breakaway_motion_m: float = 0.0,
) -> ExcitationOptions:
    """Build validated :class:`ExcitationOptions`.

    Parameters
    ----------
    kind : {"chirp", "multisine", "prbs"}
    duration_s : float
        Recorded length of each trial [s].
    trials : int
        Number of trials.
    amplitude_N : float
        Excitation amplitude [N].
    band_Hz : (float, float)
        Frequency band [Hz] (chirp sweep, multisine tones, PRBS clock = upper).
    rest_s : float
        Rest between trials [s].
    force_noise_N : float
        1 sigma [N] of white actuator noise added to the written force but not
        recorded (for simulated devices without noise of their own).
    position_range_m : float
        Allowed excursion [m] from the start position.
    centring_stiffness_N_per_m : float
        Gentle centring spring [N/m] (part of the recorded command).
    max_force_N : float
        Force clip [N]; 0 uses the device's limit.
    seed : int
        PRBS start state and noise seed.
    clock : {"auto", "host", "device", "lockstep"}
        Real-time loop clock; ``"auto"`` is lockstep on simulated devices and the
        device clock on ``hid://`` / ``usb://``.
    watchdog_s : float
        The loop's watchdog [s]: a trial stops after this long without a fresh sample.
    high_band_amplitude_N : float
        Amplitude [N] of the high-band chirp added over each trial so that the
        record covers the band a structural mode or amplifier lag needs; 0
        turns it off. Lowered to fit the device's force limit.
    high_band_Hz : (float, float)
        High-band sweep [Hz]; an end of 0 is 0.25/T (250 Hz at a 1 kHz loop).
    breakaway_cycles : int
        Dwell-and-ramp cycles appended to each trial so that the record shows a
        breakaway force (stiction): a rest, then a slow force ramp in alternating
        directions that ends as soon as the handle moves; 0 turns them off. Each
        trial is then ``duration_s + breakaway_cycles * breakaway_cycle_s`` long.
    breakaway_cycle_s : float
        Length of each breakaway cycle [s].
    breakaway_dwell_s : float
        Rest at zero excitation before each ramp [s].
    breakaway_ramp_N_per_s : float
        Ramp rate [N/s].
    breakaway_peak_N : float
        Ramp ceiling [N] (lowered to the device's force limit); a ramp that
        reaches it without motion is reported in the summary's warnings.
    breakaway_motion_m : float
        Motion from the ramp's start that ends a ramp [m]; 0 is 5 encoder counts.
    """
    o = ExcitationOptions()
    o.kind = kind
    o.duration_s = float(duration_s)
    o.trials = int(trials)
    o.amplitude_N = float(amplitude_N)
    o.f_start_Hz, o.f_stop_Hz = (float(band_Hz[0]), float(band_Hz[1]))
    o.rest_s = float(rest_s)
    o.force_noise_N = float(force_noise_N)
    o.position_range_m = float(position_range_m)
    o.centring_stiffness_N_per_m = float(centring_stiffness_N_per_m)
    o.max_force_N = float(max_force_N)
    o.seed = int(seed)
    o.clock = clock
    o.watchdog_s = float(watchdog_s)
    o.high_band_amplitude_N = float(high_band_amplitude_N)
    o.high_band_start_Hz, o.high_band_stop_Hz = (float(high_band_Hz[0]), float(high_band_Hz[1]))
    o.breakaway_cycles = int(breakaway_cycles)
    o.breakaway_cycle_s = float(breakaway_cycle_s)
    o.breakaway_dwell_s = float(breakaway_dwell_s)
    o.breakaway_ramp_N_per_s = float(breakaway_ramp_N_per_s)
    o.breakaway_peak_N = float(breakaway_peak_N)
    o.breakaway_motion_m = float(breakaway_motion_m)
    o.validate()
    return o


def make_fit_options(
    objective: str = "l2",
    *,
    segment_length: float = 0.0,
    substeps: int = 2,
    epsilon: float = 0.0,
    l1_scale: float = 0.1,
    l1_refine_scale: float = 0.01,
    delay: float = 0.0,
    estimate_delay: bool = False,
    max_delay: float = 0.01,
    bootstrap: int = 0,
    covariance: bool = True,
    seed: int = 1,
    structure: str = "rigid",
) -> FitOptions:
    """Build validated :class:`FitOptions`.

    Parameters
    ----------
    objective : {"l2", "l1"}
    segment_length : float
        Shooting-segment length [s]; 0 chooses from the encoder step and speed.
    substeps : int
        Integration substeps per sample.
    epsilon : float
        Friction smoothing [m/s]; 0 puts it a margin above c h / (2 m).
    l1_scale, l1_refine_scale : float
        SoftLOne scales [counts] of the l1 objective (first solve, refinement).
    delay : float
        Known loop delay td [s] (when not estimated).
    estimate_delay : bool
        Estimate td in [0, max_delay] [s] from the data.
    bootstrap : int
        Segment-bootstrap refits per fit (0: none).
    covariance : bool
        Compute the Ceres covariance.
    seed : int
        Bootstrap seed.
    structure : str
        Plant elements fitted beyond the rigid mass: ``"rigid"`` or elements
        ``amp_lag``, ``mode``, ``stiction`` joined by ``+`` (``"mode+amp_lag"``).
    """
    o = FitOptions()
    o.structure = structure
    o.objective = objective
    o.segment_length_s = float(segment_length)
    o.substeps = int(substeps)
    o.friction_epsilon_m_s = float(epsilon)
    o.l1_scale_counts = float(l1_scale)
    o.l1_refine_scale_counts = float(l1_refine_scale)
    o.delay_s = float(delay)
    o.estimate_delay = bool(estimate_delay)
    o.max_delay_s = float(max_delay)
    o.bootstrap_resamples = int(bootstrap)
    o.compute_covariance = bool(covariance)
    o.bootstrap_seed = int(seed)
    o.validate()
    return o


def fit_trials(
    records: Sequence[IdentificationRecord], options: FitOptions
) -> tuple[ObjectiveResult, float]:
    """Fit every record with ``options`` and summarise over trials.

    Returns
    -------
    (ObjectiveResult, float)
        The summary and the wall time of the fits [s].

    Raises
    ------
    ValueError
        If a record cannot be fitted (the message names the trial and the problem).
    """
    if not records:
        raise ValueError("no records to fit: run at least one trial")
    fits: list[FitResult] = []
    t0 = time.perf_counter()
    for i, rec in enumerate(records):
        try:
            fits.append(fit_record(rec, options))
        except ValueError as exc:
            raise ValueError(f"trial {i + 1}: {exc}") from exc
    seconds = time.perf_counter() - t0
    held_fit, held_rms = [], []
    if len(records) > 1:
        for i, fit in enumerate(fits):
            pred = evaluate_on_record(
                records[(i + 1) % len(records)], fit.estimate, options, fit.elements
            )
            held_fit.append(pred.fit_percent)
            held_rms.append(pred.residual_rms_counts)

    def stats(values: list[float]) -> ParameterStats:
        arr = np.asarray(values, dtype=float)
        std = float(np.std(arr, ddof=1)) if arr.size > 1 else float("nan")
        return ParameterStats(float(np.mean(arr)), std)

    structure = [] if options.structure == "rigid" else options.structure.split("+")
    nan = ParameterStats(float("nan"), float("nan"))
    elements = {
        key: stats([getattr(f.elements, attr) for f in fits]) if element in structure else nan
        for key, (element, attr) in ELEMENT_PARAMETERS.items()
    }
    result = ObjectiveResult(
        structure=structure,
        elements=elements,
        objective=options.objective,
        fits=fits,
        m=stats([f.estimate.m for f in fits]),
        b=stats([f.estimate.b for f in fits]),
        c=stats([f.estimate.c for f in fits]),
        td=stats([f.estimate.td for f in fits]),
        held_out_fit_percent=float(np.mean(held_fit)) if held_fit else float("nan"),
        held_out_rms_counts=float(np.mean(held_rms)) if held_rms else float("nan"),
    )
    return result, seconds


def identify(
    device: str = "sim://phantom",
    *,
    trials: int = 10,
    objective: str = "both",
    duration_s: float = 10.0,
    excitation: str = "chirp",
    excitation_options: ExcitationOptions | None = None,
    fit_options: dict[str, Any] | None = None,
    log_dir: str | os.PathLike[str] | None = None,
    before_open: Callable[[], None] | None = None,
    after_configure: Callable[[dict[str, Any]], None] | None = None,
    structure: str = "auto",
    selection: SelectionOptions | None = None,
) -> IdentificationReport:
    """Excite ``device`` for ``trials`` trials and fit each with the objective(s).

    Parameters
    ----------
    device : str
        Device URI (``sim://phantom``, ``sim://phantom?delta=0.0015``, ``hid://...``).
    trials : int
        Number of trials (>= 2 for a standard deviation).
    objective : {"l2", "l1", "both"}
    duration_s : float
        Length of each trial [s].
    excitation : {"chirp", "multisine", "prbs"}
    excitation_options : ExcitationOptions, optional
        Full excitation settings; overrides ``duration_s``, ``excitation`` and ``trials``.
    fit_options : dict, optional
        Keyword arguments of :func:`make_fit_options` (without ``objective``).
    log_dir : path-like, optional
        Directory (created) for the real-time loop's logs, ``trial_NN.hrlog`` per
        trial and ``rest_NN.hrlog`` per rest; the fit then reads each trial's
        record from its log. Overrides ``excitation_options.log_dir``. Without
        one the records come from the loop's in-memory copy of the same records.
    before_open : callable, optional
        Called with no argument before the device is opened (e.g. "let go of
        the handle"), as :class:`hapticrig.experiments.TrialSettings` does for
        an experiment's trials.
    after_configure : callable, optional
        Called with the opened device's description (dict: uri, kind, name,
        serial, firmware_version, counts_per_m, max_force_N, period_s) once it
        is configured, before the first trial's first tick.
    structure : str
        ``"auto"`` (default): choose the plant elements the data supports
        (:func:`hapticrig._core.select_structure`, l2 fits of trials 1 and 2);
        otherwise the structure to fit (``"rigid"``, ``"mode"``, ``"mode+amp_lag"``, ...).
    selection : SelectionOptions, optional
        Elements to try and the criterion's thresholds for ``structure="auto"``.

    Returns
    -------
    IdentificationReport

    Raises
    ------
    ValueError
        Bad options or a record that cannot be fitted.
    RuntimeError
        The loop stopped early (device error, position range left: the force
        was zeroed and the message names the range) or a log failed.
    """
    if objective not in ("l2", "l1", "both"):
        raise ValueError(f'objective must be "l2", "l1" or "both", got "{objective}"')
    if structure != "auto":
        make_fit_options("l2", structure=structure)  # a bad name fails before the trials run
    eo = excitation_options or make_excitation_options(
        kind=excitation, duration_s=duration_s, trials=trials
    )
    if log_dir is not None:
        eo.log_dir = os.fspath(log_dir)
    # All trials and rests run in one session of the device, opened here so
    # that the hooks act between configuring it and the first tick.
    if before_open is not None:
        before_open()
    dev = open_device(device, calibration_dir=calibration_dir())
    try:
        dev.configure()
        if after_configure is not None:
            after_configure(dev.info().to_dict())
        run, info = run_excitation(dev, eo)
    finally:
        dev.shutdown()
    if not run.summary.usable:
        raise ValueError(f"excitation failed: {run.summary.message}")
    fit_kwargs = dict(fit_options or {})
    fit_kwargs.pop("structure", None)
    chosen: StructureSelection | None = None
    if structure == "auto":
        chosen = select_structure(
            list(run.records), make_fit_options("l2", **fit_kwargs), selection or SelectionOptions()
        )
        structure_name = chosen.structure
    else:
        structure_name = structure
    fit_kwargs["structure"] = structure_name
    objectives = OBJECTIVES if objective == "both" else (objective,)
    results: dict[str, ObjectiveResult] = {}
    seconds = 0.0
    for name in objectives:
        res, sec = fit_trials(run.records, make_fit_options(name, **fit_kwargs))
        results[name] = res
        seconds += sec
    settings = make_fit_options("l2", **fit_kwargs)
    fit_settings = {
        "method": "multiple-shooting output error, Ceres autodiff, c tanh(v/eps) friction",
        "segment_length_s": settings.segment_length_s or "auto",
        "segment_length_samples": results[objectives[0]].fits[0].segment_length_samples,
        "substeps": settings.substeps,
        "epsilon_m_s": settings.friction_epsilon_m_s or "auto",
        "epsilon_margin": settings.epsilon_margin,
        "l1": f"SoftLOne, scale {settings.l1_scale_counts} then "
        f"{settings.l1_refine_scale_counts} counts",
        "delay_s": settings.delay_s,
        "estimate_delay": settings.estimate_delay,
        "bootstrap_resamples": settings.bootstrap_resamples,
        "structure": structure_name,
        "structure_choice": "selected (held-out trial)" if chosen is not None else "given",
    }
    excitation_settings = {
        "kind": eo.kind,
        "duration_s": eo.duration_s,
        "trials": eo.trials,
        "amplitude_N": eo.amplitude_N,
        "band_Hz": [eo.f_start_Hz, eo.f_stop_Hz],
        "taper_s": eo.taper_s,
        "rest_s": eo.rest_s,
        "centring_stiffness_N_per_m": eo.centring_stiffness_N_per_m,
        "position_range_m": eo.position_range_m,
        "force_noise_N": eo.force_noise_N,
        "high_band_amplitude_N": eo.high_band_amplitude_N,
        "high_band_Hz": [eo.high_band_start_Hz, eo.high_band_stop_Hz],
        "breakaway": {
            "cycles": eo.breakaway_cycles,
            "cycle_s": eo.breakaway_cycle_s,
            "dwell_s": eo.breakaway_dwell_s,
            "ramp_N_per_s": eo.breakaway_ramp_N_per_s,
            "peak_N": eo.breakaway_peak_N,
            "motion_m": eo.breakaway_motion_m or "5 counts",
            "forces_N": [float(f) for f in run.summary.breakaway_forces_N],
            "misses": int(run.summary.breakaway_misses),
        },
        "loop": f"real-time loop, {run.clock} clock",
        "log_dir": eo.log_dir or None,
        "summary": run.summary.brief_report(),
    }
    return IdentificationReport(
        results=results,
        records=list(run.records),
        device_info=dict(info),
        excitation=excitation_settings,
        fit_settings=fit_settings,
        fit_seconds=seconds + (chosen.seconds if chosen is not None else 0.0),
        log_paths=[p for p in run.log_paths if p],
        selection=chosen,
    )


def _snap_delay(td: float, period: float) -> float:
    """td rounded to whole samples when within 1e-6 of one (the model file needs k integer
    for the discrete analysis; an estimated fractional delay is kept as is)."""
    k = round(td / period)
    return k * period if abs(td / period - k) < 1e-6 else td


def _selection_json(sel: StructureSelection | None) -> dict[str, Any] | None:
    """The structure selection as JSON: criterion, coverage, reasons, warnings, candidates."""
    if sel is None:
        return None
    return {
        "elements": list(sel.elements),
        "criterion": sel.criterion,
        "coverage": sel.coverage,
        "excited_band_Hz": [sel.excited_low_hz, sel.excited_high_hz],
        "reasons": list(sel.reasons),
        "warnings": list(sel.warnings),
        "residual_peaks_Hz": [p.frequency_hz for p in sel.residual_peaks],
        "seconds": sel.seconds,
        "candidates": [
            {
                "structure": c.structure,
                "base": c.base,
                "accepted": c.accepted,
                "held_out_rms_counts": c.held_out_rms_counts,
                "fit_rms_counts": c.fit_rms_counts,
                "bic_gain": c.bic_gain,
                "rss_reduction": c.rss_reduction,
                "verdict": c.verdict,
                "m": c.estimate.m,
                "b": c.estimate.b,
                "c": c.estimate.c,
                "mode_f_hz": c.elements.mode_f_hz,
                "mode_zeta": c.elements.mode_zeta,
                "mode_mass_ratio": c.elements.mode_mass_ratio,
                "amp_bw_hz": c.elements.amp_bw_hz,
                "c_static": c.elements.c_static,
            }
            for c in sel.candidates
        ],
    }


def _params(p: Any) -> dict[str, float]:
    return {"m": p.m, "b": p.b, "c": p.c, "td": p.td}


def _triple(v: Any) -> str:
    if v is None:
        return "not computed"
    return f"m {1e3 * v[0]:.3g} g, b {v[1]:.3g} Ns/m, c {v[2]:.3g} N"
