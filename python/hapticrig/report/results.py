"""The demo's ``results.json`` as typed objects, written and read back by one schema.

:class:`DemoResults` is what ``hapticrig demo`` fills step by step and saves after
each one (atomically, so an interrupted run keeps what it measured), and what
``hapticrig report --results`` loads. Each part is a small frozen dataclass whose
fields carry their units; they unpack like tuples (``B, f0, n, *_ = row``).
"""

from __future__ import annotations

import dataclasses
import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar, Self

import numpy as np

from ..jsonsafe import dumps

__all__ = [
    "RESULTS_SCHEMA",
    "DemoResults",
    "EnvelopeVerdict",
    "Fig20",
    "Fig20Row",
    "Fig21",
    "ForceHistory",
    "GainsCheck",
    "Identification",
    "ImpulseRun",
    "LoopRun",
    "MaliciousOnset",
    "Prediction",
    "Recommended",
    "RegionGains",
    "ResultsError",
    "load_results",
]

RESULTS_SCHEMA = "hapticrig.demo_results/2"


class ResultsError(ValueError):
    """A results file that is not JSON, has another schema or lacks a field."""


class _Part:
    """from_dict/to_dict/iteration shared by the parts (dataclasses)."""

    # field name -> part type of a nested member (or of each item of a list member)
    _nested: ClassVar[dict[str, type]] = {}
    # field name -> part type of each value of a mapping member
    _nested_maps: ClassVar[dict[str, type]] = {}

    def __iter__(self):
        return iter(getattr(self, f.name) for f in dataclasses.fields(self))  # type: ignore[arg-type]

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for f in dataclasses.fields(self):  # type: ignore[arg-type]
            v = getattr(self, f.name)
            if isinstance(v, _Part):
                v = v.to_dict()
            elif isinstance(v, list) and v and isinstance(v[0], _Part):
                v = [x.to_dict() for x in v]
            elif isinstance(v, dict) and any(isinstance(x, _Part) for x in v.values()):
                v = {k: x.to_dict() for k, x in v.items()}
            out[f.name] = v
        return out

    @classmethod
    def from_dict(cls, data: Any, where: str) -> Self:
        if not isinstance(data, dict):
            raise ResultsError(f"{where} must be an object, got {type(data).__name__}")
        kwargs: dict[str, Any] = {}
        for f in dataclasses.fields(cls):  # type: ignore[arg-type]
            if f.name not in data:
                required = (
                    f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING
                )
                if required:
                    raise ResultsError(f"{where} lacks '{f.name}'")
                continue
            v = data[f.name]
            sub = cls._nested.get(f.name)
            if sub is not None and v is not None:
                if isinstance(v, list):
                    v = [sub.from_dict(x, f"{where}.{f.name}[{i}]") for i, x in enumerate(v)]
                else:
                    v = sub.from_dict(v, f"{where}.{f.name}")
            item = cls._nested_maps.get(f.name)
            if item is not None:
                if not isinstance(v, dict):
                    raise ResultsError(f"{where}.{f.name} must be an object, got {v!r}")
                v = {k: item.from_dict(x, f"{where}.{f.name}.{k}") for k, x in v.items()}
            kwargs[f.name] = v
        return cls(**kwargs)


@dataclass(frozen=True)
class Identification(_Part):
    """The identified model (``model.json``'s content), the truth it is compared with
    (the simulated device's own model, None on a rig) and the Table IV-shaped table."""

    model: dict[str, Any]
    truth: dict[str, Any] | None
    table: dict[str, Any]
    model_file: str = "model.json"


@dataclass(frozen=True)
class RegionGains(_Part):
    """The stiffest gains of one region: K_max [N/m] at B [Ns/m], cut-off f0 [Hz] and
    order n (None: no filter), and the condition that binds there."""

    region: str
    K_max: float
    B: float
    f0: float | None
    n: int | None
    binding: str

    @classmethod
    def from_optimum(cls, opt: Any) -> RegionGains:
        """From a :class:`~hapticrig.analysis.search.RegionOptimum`."""
        return cls(
            str(opt.region),
            float(opt.K_max),
            float(opt.B),
            None if opt.f0 is None else float(opt.f0),
            None if opt.n is None else int(opt.n),
            str(opt.binding),
        )


@dataclass(frozen=True)
class Prediction(_Part):
    """Stiffest gains per region from the identified model with the software delay
    ``model_td_s`` [s] (Table I grid), and the search's own time ``search_s`` [s]."""

    _nested_maps: ClassVar[dict[str, type]] = {"regions": RegionGains}
    model_td_s: float
    regions: dict[str, RegionGains]
    search_s: float | None = None


@dataclass(frozen=True)
class Fig20Row(_Part):
    """One Fig. 20 setting: measured and predicted uncoupled K_max [N/m].

    ``simulated_n`` is the order actually run (0 when B = 0 has no filter and one
    measurement stands for every (f0, n)); ``relative_error`` is measured over the
    friction-corrected prediction of the identified model, minus 1.
    """

    B: float
    f0: float
    n: int
    simulated_n: int
    measured_K_max: float
    bracket: list[float]
    trials: int
    predicted_identified_friction: float
    predicted_identified_linear: float
    predicted_true_friction: float | None
    relative_error: float

    @classmethod
    def from_ramp(
        cls, ramp: Any, f0: float | None, n: int, friction_K: float, linear_K: float
    ) -> Fig20Row:
        """The row of a stability-ramp result standing for setting (f0 [Hz], n), against the
        identified model's friction-corrected and linear (21) predictions [N/m]."""
        return cls(
            B=float(ramp.B),
            f0=f0,
            n=int(n),
            simulated_n=int(ramp.n),
            measured_K_max=float(ramp.measured_K_max),
            bracket=[float(k) for k in ramp.bracket],
            trials=len(ramp.trials),
            predicted_identified_friction=float(friction_K),
            predicted_identified_linear=float(linear_K),
            predicted_true_friction=ramp.predicted_K_max_friction,
            relative_error=float(ramp.measured_K_max) / float(friction_K) - 1.0,
        )


@dataclass(frozen=True)
class Fig20(_Part):
    """The Fig. 20 stability ramps on ``device`` with impulse ``impulse_velocity_m_s`` [m/s]."""

    _nested: ClassVar[dict[str, type]] = {"rows": Fig20Row}
    device: str
    impulse_velocity_m_s: float
    note: str
    rows: list[Fig20Row] = field(default_factory=list)

    @property
    def max_abs_error(self) -> float:
        """Largest |relative error| over the rows (0 with no rows)."""
        return max((abs(r.relative_error) for r in self.rows), default=0.0)

    def add(self, measurement: Any) -> None:
        """Record one :class:`~hapticrig.experiments.paper_checks.Fig20Measurement`: a row
        for every (f0, n) it stands for."""
        m = measurement
        for f0, n in m.stands_for:
            row = Fig20Row.from_ramp(m.result, f0, n, m.predicted_friction_K, m.predicted_linear_K)
            self.rows.append(row)


@dataclass(frozen=True)
class MaliciousOnset(_Part):
    """Measured malicious-touch onset K [N/m] at damping B [Ns/m] against (52)."""

    B: float
    measured_onset_K: float
    predicted_identified_K: float
    relative_error: float

    @classmethod
    def from_onset(cls, B: float, onset_K: float, predicted_K: float) -> MaliciousOnset:
        """Measured onset against the prediction [N/m] at damping B [Ns/m]."""
        return cls(float(B), float(onset_K), float(predicted_K), onset_K / predicted_K - 1.0)


@dataclass(frozen=True)
class ForceHistory(_Part):
    """A limit-cycle trial at K [N/m], B [Ns/m] with the last part of its force record
    (``t`` [s], ``F_a`` [N]); ``predicted_onset_identified_K`` is (53) or (52) [N/m]."""

    K: float
    B: float
    limit_cycle: bool
    predicted_onset_identified_K: float
    t: list[float]
    F_a: list[float]
    amplitude_counts: float | None = None
    frequency_hz: float | None = None
    reason: str = ""

    @classmethod
    def from_trial(cls, trial: Any, predicted_onset_K: float, keep_s: float = 0.2) -> ForceHistory:
        """A limit-cycle or malicious-touch trial (run with its record kept), its record cut
        to the last ``keep_s`` [s]."""
        t = np.asarray(trial.t, dtype=float)
        keep = t >= t[-1] - keep_s
        return cls(
            K=float(trial.K),
            B=float(trial.B),
            limit_cycle=bool(trial.limit_cycle),
            predicted_onset_identified_K=float(predicted_onset_K),
            t=t[keep].tolist(),
            F_a=np.asarray(trial.F_a, dtype=float)[keep].tolist(),
            amplitude_counts=trial.amplitude_counts,
            frequency_hz=trial.frequency_hz,
            reason=trial.reason,
        )


@dataclass(frozen=True)
class Fig21(_Part):
    """The Fig. 21 checks on ``device`` at cut-off ``f0`` [Hz], order ``n``, with the
    quantizer ``delta_m`` [m] and delay ``td_s`` [s] the predictions use."""

    _nested: ClassVar[dict[str, type]] = {
        "malicious": MaliciousOnset,
        "uncoupled": ForceHistory,
        "malicious_histories": ForceHistory,
    }
    device: str
    f0: float
    n: int
    delta_m: float
    td_s: float
    malicious: list[MaliciousOnset] = field(default_factory=list)
    uncoupled: list[ForceHistory] = field(default_factory=list)
    malicious_histories: list[ForceHistory] = field(default_factory=list)

    def add(self, item: Any, keep_s: float = 0.2) -> None:
        """Record one :class:`~hapticrig.experiments.paper_checks.Fig21Item` (the uncoupled
        trials keep the last ``keep_s`` [s] of their force record)."""
        if item.kind == "malicious-onset":
            onset = MaliciousOnset.from_onset(item.setting.B, item.result.onset_K, item.predicted_K)
            self.malicious.append(onset)
        elif item.kind == "uncoupled-trial":
            self.uncoupled.append(ForceHistory.from_trial(item.result, item.predicted_K, keep_s))
        elif item.kind == "malicious-trial":
            self.malicious_histories.append(ForceHistory.from_trial(item.result, item.predicted_K))
        else:
            raise ValueError(f"unknown Fig. 21 item kind {item.kind!r}")


@dataclass(frozen=True)
class Recommended(_Part):
    """An envelope's recommended gains: K [N/m], B [Ns/m], f0 [Hz], n, and the stiffest
    K [N/m] of the region with the condition binding there."""

    region: str
    K_N_per_m: float
    B_Ns_per_m: float
    f0_Hz: float
    n: int
    stiffest_K_N_per_m: float
    binding: str


@dataclass(frozen=True)
class EnvelopeVerdict(_Part):
    """Gains checked against an envelope: inside or the violations, the region matched
    and its stiffness limit [N/m] (:class:`~hapticrig.envelope.EnvelopeCheck`)."""

    inside: bool
    violations: list[str]
    region: str | None
    limit_K_N_per_m: float | None

    @classmethod
    def from_check(cls, check: Any) -> EnvelopeVerdict:
        return cls(bool(check.inside), list(check.violations), check.region, check.limit_K_N_per_m)


@dataclass(frozen=True)
class GainsCheck(_Part):
    """The exported envelope (``file``, beside results.json), its recommended gains
    and the checks made on it: the recommended point inside, 1.3 x the predicted
    stability limit [N/m] refused (``over_1p3``, with the envelope's reasons)."""

    _nested: ClassVar[dict[str, type]] = {
        "recommended": Recommended,
        "inside": EnvelopeVerdict,
        "over_1p3": EnvelopeVerdict,
    }
    file: str
    recommended: Recommended
    inside: EnvelopeVerdict
    stability_limit_at_recommended: float
    over_1p3: EnvelopeVerdict

    @classmethod
    def from_envelope(
        cls, envelope: dict[str, Any], file: str, stability_limit_K: float, device_serial: str
    ) -> GainsCheck:
        """Check ``envelope``'s recommended gains, and 1.3 x ``stability_limit_K`` [N/m] (the
        predicted (21) at the recommended B, f0, n), for the device of ``device_serial``."""
        from ..envelope import check_gains

        rec = envelope["recommended"]
        B, f0, n = rec["B_Ns_per_m"], rec["f0_Hz"], rec["n"]
        inside = check_gains(envelope, rec["K_N_per_m"], B, f0, n, device_serial=device_serial)
        over = check_gains(envelope, 1.3 * stability_limit_K, B, f0, n, device_serial=device_serial)
        return cls(
            file,
            Recommended.from_dict(rec, "recommended"),
            EnvelopeVerdict.from_check(inside),
            float(stability_limit_K),
            EnvelopeVerdict.from_check(over),
        )


@dataclass(frozen=True)
class LoopRun(_Part):
    """The recommended gains on the real-time loop: how it ended and its log file."""

    device: str
    log: str
    reason: str
    message: str
    ticks: int
    brake_ticks: int | None
    duration_s: float = 10.0


@dataclass(frozen=True)
class ImpulseRun(_Part):
    """Gains K [N/m], B [Ns/m], f0 [Hz], n under repeated impulses, and the verdicts.

    ``t`` [s], ``x_hat`` [m], ``F_a`` [N] are the record, thinned for the file;
    ``stop_reason`` is why the loop ended.
    """

    device: str
    K: float
    B: float
    f0: float
    n: int
    unstable: bool
    limit_cycle: bool
    decay_ratios: list[float]
    cycle_reasons: list[str]
    t: list[float]
    x_hat: list[float]
    F_a: list[float]
    stop_reason: str = "completed"


@dataclass
class DemoResults(_Part):
    """Everything ``hapticrig demo`` measured; ``status`` says where it stopped.

    Parts are None until their step has run. :meth:`save` rewrites the file
    atomically; :func:`load_results` reads it back.
    """

    _nested: ClassVar[dict[str, type]] = {
        "identification": Identification,
        "prediction": Prediction,
        "fig20": Fig20,
        "fig21": Fig21,
        "gains": GainsCheck,
        "loop_run": LoopRun,
        "impulse_run": ImpulseRun,
    }
    device: str
    quick: bool
    started_utc: str
    version: str
    fig20_settings: dict[str, Any]
    schema: str = RESULTS_SCHEMA
    status: str = "starting"
    steps: list[str] = field(default_factory=list)
    wall_s: float | None = None
    identification: Identification | None = None
    prediction: Prediction | None = None
    fig20: Fig20 | None = None
    fig21: Fig21 | None = None
    gains: GainsCheck | None = None
    loop_run: LoopRun | None = None
    impulse_run: ImpulseRun | None = None
    # the directory the file was read from (files it names are relative to it); not saved
    directory: Path | None = field(default=None, compare=False)

    def to_dict(self) -> dict[str, Any]:
        d = super().to_dict()
        d.pop("directory")
        return d

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write ``path`` (standard JSON: NaN and infinity become null) atomically."""
        p = Path(path)
        tmp = p.with_suffix(".json.tmp")
        tmp.write_text(dumps(self.to_dict(), indent=1) + "\n")
        os.replace(tmp, p)
        return p

    def step(self, name: str) -> None:
        """Record that step ``name`` has started."""
        self.status = f"running: {name}"
        self.steps.append(name)


def load_results(path: str | os.PathLike[str]) -> DemoResults:
    """Read a demo ``results.json``.

    Parameters
    ----------
    path : path-like
        The file ``hapticrig demo`` wrote in its output directory.

    Returns
    -------
    DemoResults
        With ``directory`` set to the file's directory.

    Raises
    ------
    FileNotFoundError
        The file does not exist.
    ResultsError
        Not JSON, another schema, or a missing field (the message names the file and it).
    """
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"results file '{p}' does not exist; run `hapticrig demo` first")
    try:
        data = json.loads(p.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ResultsError(f"{p}: not valid JSON ({exc})") from exc
    if not isinstance(data, dict) or data.get("schema") != RESULTS_SCHEMA:
        got = data.get("schema") if isinstance(data, dict) else type(data).__name__
        raise ResultsError(
            f"{p}: schema must be '{RESULTS_SCHEMA}', got {got!r}; "
            "give the results.json a demo wrote"
        )
    data.pop("directory", None)
    try:
        res = DemoResults.from_dict(data, "results")
    except ResultsError as exc:
        raise ResultsError(f"{p}: {exc}; give the results.json a demo wrote") from exc
    res.directory = p.resolve().parent
    return res
