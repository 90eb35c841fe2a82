"""The experiment registry: each experiment defined once, read by every front end.

An :class:`Experiment` holds everything about one experiment that
``hapticrig validate``, scenes (:mod:`hapticrig.scene_run`), the demo and
the report need: its name and description, its options type (whose
defaults are the protocol, e.g. the onset grid of the limit-cycle search),
how to run it on a device for one setting of the law, what the analysis
predicts for that setting, the JSON-ready table row of a result, the
columns of the text table and the figure. Adding an experiment is one
entry in :data:`EXPERIMENTS` (and its module).

Registered: ``stability`` (VI-A ramp for K_max), ``uncoupled-limit-cycle``
(VI-B, onset grid or fixed K), ``malicious-touch`` (VI-B, primed user's
onset, fixed-K trials with the primed user or human-like presses, or a
recorded touch on a rig), ``impulse-run`` (fixed gains, an impulse every
few seconds) and ``run`` (the law for a while, nobody touching).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, fields, is_dataclass, replace
from typing import Any, NamedTuple

from ..analysis.quantization import malicious_k_max, uncoupled_lc_k_max
from ..device import DeviceSpec
from .impulse_amplitude import friction_corrected_boundary
from .impulse_run import ImpulseRunOptions, ImpulseRunResult, run_with_impulses
from .laws import LawSpec
from .limit_cycles import (
    LimitCycleOptions,
    LimitCycleResult,
    OnsetResult,
    find_uncoupled_onset,
    run_uncoupled_limit_cycle,
)
from .malicious import (
    MaliciousOnsetResult,
    MaliciousTouchOptions,
    MaliciousTouchResult,
    PrimedUser,
    find_malicious_onset,
    human_like_scripts,
    record_malicious_touch,
    run_malicious_touch,
)
from .stability_ramp import StabilityRampOptions, StabilityRampResult, measure_uncoupled_k_max
from .trials import run_trial

__all__ = [
    "EXPERIMENTS",
    "Column",
    "Experiment",
    "RunOptions",
    "RunResult",
    "Setting",
    "experiment",
    "format_table",
]


@dataclass(frozen=True)
class Setting:
    """One setting of the law an experiment runs at.

    Attributes
    ----------
    B : float
        Virtual damping [Ns/m].
    f0 : float or None
        Filter cut-off [Hz] (None: no filter).
    n : int
        Filter order.
    K : float or None
        Stiffness [N/m] of a fixed-K trial; None for a boundary search.
    law : LawSpec
        The law family (spring-damper by default; its K, B, f0, n are
        replaced by the setting's).
    """

    B: float
    f0: float | None
    n: int
    K: float | None = None
    law: LawSpec = field(default_factory=LawSpec)

    def describe(self) -> str:
        """``B=0.5 f0=30 n=2`` (and ``K=...``) for progress lines."""
        k = "" if self.K is None else f" K={self.K:g}"
        return f"B={self.B:g} f0={self.f0} n={self.n}{k}"


@dataclass(frozen=True)
class Column:
    """A column of the text table: title, row key, format spec ('' for str)."""

    title: str
    key: str
    spec: str = "10.3f"


class RunOptions(NamedTuple):
    """Settings of the ``run`` experiment.

    Attributes
    ----------
    duration_s : float
        Run length [s] (default 10).
    """

    duration_s: float = 10.0


class RunResult(NamedTuple):
    """A run of the law with nobody touching: why the loop ended.

    Attributes
    ----------
    reason : str
        The loop's stop reason (``completed``, ``instability``, ...).
    message : str
        The loop's sentence.
    samples : int
        Fresh samples recorded.
    peak_x_hat_m : float
        Largest |x_hat| [m].
    peak_force_N : float
        Largest |F_a| [N].
    """

    reason: str
    message: str
    samples: int
    peak_x_hat_m: float
    peak_force_N: float

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dictionary."""
        return self._asdict()


Runner = Callable[[DeviceSpec, Setting, Any, Callable[[Any], None] | None, bool], Any]


@dataclass(frozen=True)
class Experiment:
    """One experiment, defined once.

    Attributes
    ----------
    name : str
        Registry key, also the scene's ``type`` and ``validate --experiment``.
    description : str
        One paragraph for help texts and the report.
    options_type : type
        Its options (NamedTuple or frozen dataclass); the defaults are the protocol.
    result_types : tuple of type
        What :attr:`run` returns (a search's and a fixed-K trial's result).
    prediction : str
        What the predicted column is (e.g. "friction-corrected (21)").
    run : callable
        ``run(spec, setting, options, on_trial, keep_record) -> result``.
    predict : callable
        ``predict(model, setting, options) -> float`` [N/m], NaN if none.
    row : callable
        ``row(result) -> dict``, JSON-ready: ``measured``, ``predicted``,
        ``ratio`` and the result's own fields (trials counted).
    columns, trial_columns : tuple of Column
        Text table of a search's rows and of fixed-K trials' rows.
    plot : callable or None
        ``plot(model, results, path, title)`` writes the figure.
    needs_gains : bool
        The experiment varies the law's gains (an LTI law cannot be used).
    """

    name: str
    description: str
    options_type: type
    result_types: tuple[type, ...]
    prediction: str
    run: Runner
    predict: Callable[[Any, Setting, Any], float]
    row: Callable[[Any], dict[str, Any]]
    columns: tuple[Column, ...]
    trial_columns: tuple[Column, ...] = ()
    plot: Callable[[Any, Sequence[Any], str, str], None] | None = None
    needs_gains: bool = True

    @property
    def option_names(self) -> tuple[str, ...]:
        """The fields of this experiment's options, in order."""
        opts = self.options_type()
        return tuple(f.name for f in fields(opts)) if is_dataclass(opts) else opts._fields

    def options(self, base: Any = None, **overrides: Any) -> Any:
        """Options with the given fields replaced (None values are left at the default).

        Raises
        ------
        ValueError
            A field this experiment's options do not have; the message lists them.
        """
        opts = base if base is not None else self.options_type()
        names = self.option_names
        given = {k: v for k, v in overrides.items() if v is not None}
        unknown = sorted(set(given) - set(names))
        if unknown:
            raise ValueError(
                f"experiment {self.name!r} has no option {', '.join(unknown)}; its options "
                f"are {', '.join(names)}"
            )
        return replace(opts, **given) if is_dataclass(opts) else opts._replace(**given)

    def table(self, rows: Sequence[Mapping[str, Any]]) -> str:
        """The text table of ``rows`` (fixed-K trial rows use :attr:`trial_columns`)."""
        trial = bool(rows) and rows[0].get("K") is not None and bool(self.trial_columns)
        cols = (Column("B", "B", "5.2f"), Column("f0", "f0", "6.1f"), Column("n", "n", "2d")) + (
            self.trial_columns if trial else self.columns
        )
        return format_table(cols, rows)


def format_table(columns: Sequence[Column], rows: Sequence[Mapping[str, Any]]) -> str:
    """Rows under a header; numbers by each column's spec, missing or non-finite as '-'."""

    def cell(c: Column, v: Any) -> str:
        width = max(
            len(c.title), int("".join(ch for ch in c.spec.split(".")[0] if ch.isdigit()) or 6)
        )
        if isinstance(v, bool) or isinstance(v, str) or not c.spec:
            return f"{v!s:>{width}s}"
        if v is None or (isinstance(v, float) and not math.isfinite(v)):
            return f"{'-':>{width}s}"
        return f"{format(v, c.spec):>{width}s}"

    header = " ".join(cell(c, c.title) for c in columns)
    lines = [header] + [" ".join(cell(c, r.get(c.key)) for c in columns) for r in rows]
    return "\n".join(lines)


def _ratio(measured: float, predicted: float) -> float:
    if predicted and math.isfinite(predicted) and math.isfinite(measured):
        return measured / predicted
    return math.nan


def _law(setting: Setting) -> LawSpec | None:
    if setting.law.kind == "spring-damper":
        return None
    return setting.law


# -- stability --------------------------------------------------------------------------
def _run_stability(spec, s: Setting, o, on_trial, keep_record) -> StabilityRampResult:
    if s.K is not None:
        raise ValueError("the stability ramp searches K_max: drop the fixed K (--K)")
    return measure_uncoupled_k_max(spec, s.B, s.f0, s.n, o, on_trial=on_trial, law=_law(s))


def _predict_stability(model, s: Setting, o) -> float:
    return friction_corrected_boundary(model, s.B, s.f0, s.n, o.impulse_velocity_m_s).k_max_N_per_m


def _row_stability(r: StabilityRampResult) -> dict[str, Any]:
    d = r.to_dict()
    d["trials"] = len(r.trials)
    d["K"] = None
    d["measured"] = r.measured_K_max
    d["predicted"] = r.predicted_K_max_friction
    return d


def _plot_stability(model, results, path, title) -> None:
    from .plotting import plot_stability_boundaries

    plot_stability_boundaries(model, results, path)


# -- uncoupled limit cycle --------------------------------------------------------------
def _run_uncoupled(spec, s: Setting, o, on_trial, keep_record):
    if s.K is not None:
        return run_uncoupled_limit_cycle(
            spec, s.K, s.B, s.f0, s.n, o, keep_record=keep_record, law=_law(s)
        )
    return find_uncoupled_onset(spec, s.B, s.f0, s.n, None, o, on_trial=on_trial, law=_law(s))


def _predict_uncoupled(model, s: Setting, o) -> float:
    return uncoupled_lc_k_max(model, s.B, s.f0, s.n)


def _trial_row(r: LimitCycleResult | MaliciousTouchResult) -> dict[str, Any]:
    d = r.to_dict()
    d["measured"] = math.nan
    d["predicted"] = r.predicted_onset_K
    d["ratio"] = math.nan
    return d


def _onset_row(r: OnsetResult | MaliciousOnsetResult) -> dict[str, Any]:
    d = r.to_dict()
    first = r.first_cycle
    d.pop("first_cycle")
    d["trials"] = len(r.trials)
    d["K"] = None
    d["B"], d["f0"], d["n"] = (
        (r.trials[0].B, r.trials[0].f0, r.trials[0].n)
        if r.trials
        else (
            math.nan,
            None,
            0,
        )
    )
    d["limit_cycle"] = first is not None and first.limit_cycle
    d["amplitude_counts"] = first.amplitude_counts if first is not None else math.nan
    d["frequency_hz"] = first.frequency_hz if first is not None else math.nan
    d["measured"] = r.onset_K
    d["predicted"] = r.predicted_onset_K
    return d


def _row_uncoupled(r) -> dict[str, Any]:
    if isinstance(r, LimitCycleResult):
        return _trial_row(r)
    d = _onset_row(r)
    d["grid_points"] = len(r.trials) if r.first_cycle is None else None
    return d


def _plot_quantization(kind: str):
    def plot(model, results, path, title) -> None:
        from .plotting import plot_force_histories, plot_quantization_boundaries

        if results and isinstance(results[0], LimitCycleResult | MaliciousTouchResult):
            plot_force_histories(results, path, title=title)
            return
        onsets = [(r.trials[0].B, r.onset_K) for r in results if r.trials]
        first = next((r.trials[0] for r in results if r.trials), None)
        f0, n = (first.f0, first.n) if first is not None else (None, 0)
        plot_quantization_boundaries(model, f0, n, path=path, **{kind: onsets})

    return plot


# -- malicious touch --------------------------------------------------------------------
class MaliciousExperimentOptions(NamedTuple):
    """Settings of the malicious-touch experiment (units in the names).

    Attributes
    ----------
    trial : MaliciousTouchOptions
        One trial's settle and analysis windows.
    user : str
        ``"primed"`` (worst case, default) or ``"human"`` (a sweep of
        human-like presses; a fixed-K trial is a hit if any press vibrates).
    rel_tol : float
        Relative bracket of the onset bisection (default 1e-3).
    recording_s : float or None
        On a rig: record a person's touch for this long [s] (the scripted
        users are simulated only).
    """

    trial: MaliciousTouchOptions = MaliciousTouchOptions()
    user: str = "primed"
    rel_tol: float = 1e-3
    recording_s: float | None = None


def _run_malicious(spec: DeviceSpec, s: Setting, o, on_trial, keep_record):
    spec = DeviceSpec.parse(spec)
    if o.user not in ("primed", "human"):
        raise ValueError(f"malicious-touch user must be 'primed' or 'human', got {o.user!r}")
    if not spec.simulated:
        from .trials import scripted_user_refusal

        if o.recording_s is None or s.K is None:
            raise ValueError(
                f"{scripted_user_refusal(spec)}; give --duration SECONDS and --K for the recording"
            )
        return record_malicious_touch(
            spec, s.K, s.B, s.f0, s.n, duration_s=o.recording_s, keep_record=True, law=_law(s)
        )
    if s.K is None:
        if o.user != "primed":
            raise ValueError(
                "the onset search uses the primed user; give --K for human-like presses"
            )
        return find_malicious_onset(
            spec,
            s.B,
            s.f0,
            s.n,
            PrimedUser(),
            o.trial,
            rel_tol=o.rel_tol,
            on_trial=on_trial,
            law=_law(s),
        )
    if o.user == "primed":
        return run_malicious_touch(
            spec, s.K, s.B, s.f0, s.n, PrimedUser(), o.trial, keep_record=True, law=_law(s)
        )
    trials = [
        run_malicious_touch(spec, s.K, s.B, s.f0, s.n, u, o.trial, keep_record=True, law=_law(s))
        for u in human_like_scripts(spec.model(), s.K)
    ]
    hits = [t for t in trials if t.limit_cycle]
    return hits[0] if hits else trials[0]


def _predict_malicious(model, s: Setting, o) -> float:
    return malicious_k_max(model, s.B, s.f0, s.n)


def _row_malicious(r) -> dict[str, Any]:
    if isinstance(r, MaliciousTouchResult):
        return _trial_row(r)
    d = _onset_row(r)
    d["bracket"] = list(r.bracket)
    return d


# -- impulse run and run ----------------------------------------------------------------
def _run_impulses(spec, s: Setting, o, on_trial, keep_record) -> ImpulseRunResult:
    if s.K is None:
        raise ValueError("the impulse run renders fixed gains: give K [N/m]")
    return run_with_impulses(spec, s.K, s.B, s.f0 or 0.0, s.n, o, law=_law(s))


def _row_impulses(r: ImpulseRunResult) -> dict[str, Any]:
    d = r.to_dict(keep_every=10)
    for key in ("t", "x_hat", "F_a"):
        d.pop(key)
    d["measured"] = math.nan
    d["predicted"] = math.nan
    d["ratio"] = math.nan
    return d


def _run_plain(spec, s: Setting, o: RunOptions, on_trial, keep_record) -> RunResult:
    spec = DeviceSpec.parse(spec)
    law = s.law if s.law.kind == "lti" else s.law.with_gains(s.K or 0.0, s.B, s.f0, s.n)
    rec = run_trial(spec, law.build(float(spec.model().T)), duration_s=o.duration_s)
    peak_x = float(abs(rec.x_hat).max()) if rec.x_hat.size else math.nan
    peak_f = float(abs(rec.F_a).max()) if rec.F_a.size else math.nan
    return RunResult(rec.stop_reason, rec.message, int(rec.t.size), peak_x, peak_f)


def _row_plain(r: RunResult) -> dict[str, Any]:
    return {**r.to_dict(), "measured": math.nan, "predicted": math.nan, "ratio": math.nan}


def _nan(model, s, o) -> float:
    return math.nan


_CYCLE_TRIAL = (
    Column("K", "K", "9.3f"),
    Column("cycle", "limit_cycle", ""),
    Column("amp [cnt]", "amplitude_counts", "9.2f"),
    Column("f [Hz]", "frequency_hz", "8.2f"),
    Column("onset", "predicted_onset_K", "9.3f"),
    Column("pred", "predicted_limit_cycle", ""),
    Column("pred f", "predicted_frequency_hz", "8.2f"),
)
_ONSET = (
    Column("onset K", "measured"),
    Column("predicted", "predicted"),
    Column("ratio", "ratio", "7.4f"),
    Column("amp [cnt]", "amplitude_counts", "9.2f"),
    Column("f [Hz]", "frequency_hz", "8.2f"),
)

EXPERIMENTS: dict[str, Experiment] = {
    e.name: e
    for e in (
        Experiment(
            name="stability",
            description=(
                "uncoupled stability ramp (Sec. VI-A): impulse, envelope-growth detector, "
                "coarse K ramp then bisection; compared with Inequality (21) and with the "
                "friction-corrected boundary at the impulse's amplitude"
            ),
            options_type=StabilityRampOptions,
            result_types=(StabilityRampResult,),
            prediction="friction-corrected (21) at the impulse's amplitude",
            run=_run_stability,
            predict=_predict_stability,
            row=_row_stability,
            columns=(
                Column("measured", "measured_K_max"),
                Column("(21)", "predicted_K_max"),
                Column("ratio", "ratio", "7.4f"),
                Column("friction", "predicted_K_max_friction"),
                Column("ratio", "ratio_friction", "7.4f"),
                Column("V [m/s]", "oscillation_velocity_m_s", "8.3f"),
            ),
            plot=_plot_stability,
        ),
        Experiment(
            name="uncoupled-limit-cycle",
            description=(
                "uncoupled quantization limit cycles (Sec. VI-B): impulse, then a sustained "
                "bounded oscillation after the transient, over the onset grid of the options "
                "or at fixed K; compared with (53) and Eq. (27)"
            ),
            options_type=LimitCycleOptions,
            result_types=(OnsetResult, LimitCycleResult),
            prediction="(53)",
            run=_run_uncoupled,
            predict=_predict_uncoupled,
            row=_row_uncoupled,
            columns=_ONSET,
            trial_columns=_CYCLE_TRIAL,
            plot=_plot_quantization("uncoupled"),
        ),
        Experiment(
            name="malicious-touch",
            description=(
                "malicious touch (Sec. VI-B): a primed worst-case user on the back-and-forth "
                "orbit (or human-like light presses; on a rig, a recorded touch); onset "
                "bisection or fixed K; compared with (52)"
            ),
            options_type=MaliciousExperimentOptions,
            result_types=(MaliciousOnsetResult, MaliciousTouchResult),
            prediction="(52)",
            run=_run_malicious,
            predict=_predict_malicious,
            row=_row_malicious,
            columns=_ONSET,
            trial_columns=_CYCLE_TRIAL,
            plot=_plot_quantization("malicious"),
        ),
        Experiment(
            name="impulse-run",
            description=(
                "fixed gains for a while with an impulse every few seconds: each response "
                "must decay and show no limit cycle"
            ),
            options_type=ImpulseRunOptions,
            result_types=(ImpulseRunResult,),
            prediction="stable, no limit cycle",
            run=_run_impulses,
            predict=_nan,
            row=_row_impulses,
            columns=(
                Column("K", "K", "9.3f"),
                Column("unstable", "unstable", ""),
                Column("cycle", "limit_cycle", ""),
                Column("stop", "stop_reason", ""),
            ),
        ),
        Experiment(
            name="run",
            description="the law for a while, nobody touching: how the loop ended",
            options_type=RunOptions,
            result_types=(RunResult,),
            prediction="-",
            run=_run_plain,
            predict=_nan,
            row=_row_plain,
            columns=(
                Column("reason", "reason", ""),
                Column("samples", "samples", "8d"),
                Column("peak x [m]", "peak_x_hat_m", "10.3g"),
                Column("peak F [N]", "peak_force_N", "10.3g"),
            ),
            needs_gains=False,
        ),
    )
}


def experiment(name: str) -> Experiment:
    """The registered experiment ``name``.

    Raises
    ------
    ValueError
        Unknown name; the message lists the registered ones.
    """
    try:
        return EXPERIMENTS[name]
    except KeyError:
        raise ValueError(
            f"experiment {name!r} is not registered; choose from {', '.join(EXPERIMENTS)}"
        ) from None
