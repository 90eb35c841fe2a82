"""The three jobs end to end: identify, predict and validate, export safe gains, report.

:func:`run_demo` does what ``hapticrig demo`` prints:

1. **Identify** the simulated Phantom (``sim://phantom``, Table IV truth) from a
   few chirp trials with a little actuator noise (l2 objective).
2. **Predict** from the *identified* model, with the 5 ms delay the paper adds
   in software: the stiffest gains of regions A1, B1, B2 (Table I grid) and
   the uncoupled boundaries of Fig. 20 (Inequality (21) and its friction
   correction at the impulse's amplitude).
3. **Validate** on ``sim://phantom?td=0.005``: the Fig. 20 stability ramps
   (f0 in {20, 30, 50, 100} Hz, n in {1, 2, 3}, B in {0, 0.5, 1} Ns/m; with
   B = 0 there is no filter, so it is measured once), and the Fig. 21 checks on
   ``sim://phantom?delta=0.0015&td=0``: primed malicious-touch onsets against
   (52) and uncoupled limit-cycle trials with their force histories.
4. **Export** the B1 envelope (:func:`export_region_envelope`) to ``gains.json``
   and run its recommended gains for 10 s with an impulse every 2 s, checking
   for growth and for limit cycles, then for 10 s on the real-time loop
   (lockstep clock, safety interlocks on, every tick logged to
   ``b1-gains-loop.hrlog``); check that gains 1.3x the predicted stability
   boundary are refused by the envelope.
5. **Report**: ``results.json`` (written after every step, so an interrupted
   run keeps what it measured, with ``status`` saying where it stopped) and an
   HTML page (:func:`write_report`).

``quick=True`` runs a documented subset (n = 2, f0 in {30, 100} Hz) for tests.
"""

from __future__ import annotations

import json
import math
import os
import time
from collections.abc import Sequence
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np

from ._core import DeviceModel
from .analysis.quantization import malicious_k_max, uncoupled_lc_k_max
from .analysis.regions import parse_region, region_sets
from .analysis.search import stiffest
from .analysis.stability import uncoupled_k_max
from .control import ControlLaw, SpringDamperLaw
from .envelope import build_envelope, check_gains, load_envelope, save_envelope
from .experiments import (
    PrimedUser,
    StabilityRampOptions,
    find_malicious_onset,
    friction_corrected_boundary,
    measure_uncoupled_k_max,
    run_malicious_touch,
    run_uncoupled_limit_cycle,
)
from .experiments.detectors import detect_sustained_oscillation
from .progress import Progress
from .sim import simulate

__all__ = [
    "DEMO_DEVICE",
    "DemoResult",
    "FIG20",
    "FIG20_QUICK",
    "ImpulseRunResult",
    "export_region_envelope",
    "load_results",
    "region_k_limit",
    "run_demo",
    "run_with_impulses",
    "write_report",
]

DEMO_DEVICE = "sim://phantom"
FIG20_TD_S = 0.005
FIG21_DELTA_M = 0.0015
FIG20 = {"B": (0.0, 0.5, 1.0), "f0": (20.0, 30.0, 50.0, 100.0), "n": (1, 2, 3)}
FIG20_QUICK = {"B": (0.0, 0.5, 1.0), "f0": (30.0, 100.0), "n": (2,)}
RESULTS_SCHEMA = "hapticrig.demo_results/1"


def _with(model: DeviceModel, **fields: float) -> DeviceModel:
    d = model.to_dict()
    d.update(fields)
    return DeviceModel.from_dict(d, source="demo")


# -- region limits and the exported envelope ---------------------------------------------
def region_k_limit(model: Any, B: float, f0: float | None, n: int, region: str = "B1") -> float:
    """Largest K [N/m] such that every 0 <= K' <= K is in ``region`` or a better one.

    For "Bq" that is the top of (uncoupled stable) ∩ (quantization region <= q)
    starting at K = 0; for "Aq" the sampled-data passivity interval caps it too.
    The envelope of a region therefore allows the region and everything safer.

    Raises
    ------
    ValueError
        For C regions (unstable: nothing to export) or a malformed name.
    """
    stab, quant, conv = parse_region(region)
    if stab == "C":
        raise ValueError(f"region {region!r} is uncoupled-unstable; export A1..A4 or B1..B4")
    sets = region_sets(model, B, f0, n, convention=conv, need_passive=(stab == "A"))
    allowed = [sets.stable]
    if quant < 4:
        allowed.append({1: sets.q1, 2: sets.q_malicious_free, 3: sets.q_uncoupled_free}[quant])
    if stab == "A":
        allowed.append(sets.passive)
    top = math.inf
    for intervals in allowed:
        first = next((iv for iv in intervals if iv[0] <= 0.0 <= iv[1]), None)
        if first is None:
            return 0.0
        top = min(top, first[1])
    return float(top)


def export_region_envelope(
    model: DeviceModel,
    region: str = "B1",
    *,
    margin: float = 0.8,
    orders: Sequence[int] = (1, 2, 3),
    f0_edges_Hz: Sequence[float] = (20.0, 30.0, 50.0, 100.0, 200.0),
    B_edges_Ns_per_m: Sequence[float] = (0.0, 0.5, 1.0, 2.0, 5.0),
    grid: int = 3,
    provenance: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """The safe-gains envelope of ``region`` for ``model`` with its recommended gains.

    Cells are every (n, f0 bin, B bin) of the edges, plus a small cell (±2 % in B
    and f0) around the stiffest gains of the region (Table I grid search). The
    recommended point is the optimum's B, f0, n with the largest K the envelope
    allows there (``margin`` times the minimum limit over that small cell, a little
    below ``margin`` times the stiffest K). Each cell's limit is the minimum of
    :func:`region_k_limit` over a ``grid`` x ``grid`` grid of the cell
    (:func:`hapticrig.envelope.build_envelope`).

    Returns
    -------
    dict
        The envelope, with an extra ``"recommended"`` member
        ``{region, K_N_per_m, B_Ns_per_m, f0_Hz, n, stiffest_K_N_per_m}``.
    """
    if not 0 < margin <= 1:
        raise ValueError(f"--margin must be in (0, 1], got {margin}; e.g. 0.8")
    parse_region(region)
    best = stiffest(model, regions=(region,), orders=orders, grid="paper").regions[region]
    if not (math.isfinite(best.K_max) and best.K_max > 0):
        raise ValueError(
            f"region {region} is empty for this model on the Table I grid (K_max = "
            f"{best.K_max}); try another region, e.g. B2"
        )
    cells = [
        (int(n), (float(a), float(b)), (float(c), float(d)))
        for n in orders
        for a, b in zip(f0_edges_Hz, f0_edges_Hz[1:], strict=False)
        for c, d in zip(B_edges_Ns_per_m, B_edges_Ns_per_m[1:], strict=False)
    ]
    n_best = int(best.n or 0)
    f_best = float(best.f0 or 0.0)
    if n_best > 0 and f_best > 0:
        cells.append(
            (n_best, (0.98 * f_best, 1.02 * f_best), (0.98 * best.B, 1.02 * best.B + 1e-9))
        )

    def k_limit(m: Any, B: float, f0: float, n: int) -> float:
        return region_k_limit(m, B, f0, n, region)

    k_limit.__name__ = f"region_k_limit[{region}]"
    prov = {"region": region, "tool": "hapticrig export-gains", **(provenance or {})}
    env = build_envelope(
        model,
        cells,
        k_max=k_limit,
        margin=margin,
        grid=grid,
        provenance=prov,
        criterion=f"region {region}: uncoupled stability (21) and quantization condition",
    )
    # the largest K the envelope allows at the optimum's B, f0, n (its own small cell)
    allowed = check_gains(env, 0.0, float(best.B), f_best if n_best else 0.0, n_best)
    env["recommended"] = {
        "region": region,
        "K_N_per_m": float(allowed.limit_K_N_per_m or 0.0),
        "B_Ns_per_m": float(best.B),
        "f0_Hz": f_best if n_best else 0.0,
        "n": n_best,
        "stiffest_K_N_per_m": float(best.K_max),
        "binding": best.binding,
    }
    return env


# -- the impulse run ---------------------------------------------------------------------
class _KickedLaw(ControlLaw):
    """The spring-damper plus a one-sample force pulse at given ticks (impulses)."""

    def __init__(self, inner: SpringDamperLaw, kicks: dict[int, float]) -> None:
        super().__init__()
        self._inner = inner
        self._kicks = kicks
        self._tick = 0

    def update(self, x_hat: float) -> float:
        force = self._inner.update(x_hat) + self._kicks.get(self._tick, 0.0)
        self._tick += 1
        return force

    def reset(self) -> None:
        self._inner.reset()
        self._tick = 0


@dataclass(frozen=True)
class ImpulseRunResult:
    """A run of fixed gains with repeated impulses.

    Attributes
    ----------
    unstable : bool
        Some impulse response did not decay (last second's peak above half the
        first second's, or a non-finite state).
    limit_cycle : bool
        A sustained bounded oscillation was detected after some impulse.
    decay_ratios : list of float
        Per impulse: peak |x_hat| of the window's last second / of its first second.
    cycle_reasons : list of str
        The limit-cycle detector's verdict per impulse.
    t, x_hat, F_a : numpy.ndarray
        The record.
    """

    unstable: bool
    limit_cycle: bool
    decay_ratios: list[float]
    cycle_reasons: list[str]
    t: np.ndarray
    x_hat: np.ndarray
    F_a: np.ndarray

    def to_dict(self, keep_every: int = 10) -> dict[str, Any]:
        return {
            "unstable": self.unstable,
            "limit_cycle": self.limit_cycle,
            "decay_ratios": self.decay_ratios,
            "cycle_reasons": self.cycle_reasons,
            "t": self.t[::keep_every].tolist(),
            "x_hat": self.x_hat[::keep_every].tolist(),
            "F_a": self.F_a[::keep_every].tolist(),
        }


def run_with_impulses(
    device: str,
    K: float,
    B: float,
    f0: float,
    n: int,
    *,
    duration_s: float = 10.0,
    every_s: float = 2.0,
    impulse_velocity_m_s: float = 0.3,
) -> ImpulseRunResult:
    """Render the gains on a simulated device with an impulse every ``every_s`` seconds.

    Each impulse is a one-sample force pulse worth ``m v0`` [N s] (alternating
    sign), added to the law's command. Each window between impulses is checked:
    the response must decay (no instability) and
    :func:`~hapticrig.experiments.detectors.detect_sustained_oscillation` on its
    second half must find no limit cycle.
    """
    from .experiments.trials import device_model

    model = device_model(device)
    T = float(model.T)
    steps = int(round(every_s / T))
    count = int(round(duration_s / every_s))
    kicks = {
        i * steps: (1 if i % 2 == 0 else -1) * float(model.m) * impulse_velocity_m_s / T
        for i in range(count)
    }
    inner = SpringDamperLaw(K=float(K), B=float(B), f0=float(f0), n=int(n), k=0, T=T)
    r = simulate(device, _KickedLaw(inner, kicks), duration_s)
    t, xh = np.asarray(r.t), np.asarray(r.x_hat)
    ratios, reasons = [], []
    unstable = not bool(np.all(np.isfinite(r.x)))
    cycle = False
    one_s = int(round(1.0 / T))
    for i in range(count):
        seg = slice(i * steps, min((i + 1) * steps, len(t)))
        x = xh[seg] - np.median(xh[seg][-one_s // 4 :])
        first = float(np.max(np.abs(x[:one_s]))) if x.size else 0.0
        last = float(np.max(np.abs(x[-one_s // 2 :]))) if x.size else 0.0
        ratio = last / first if first > 0 else 0.0
        ratios.append(ratio)
        unstable |= ratio > 0.5
        det = detect_sustained_oscillation(
            t[seg], xh[seg], delta_m=float(model.delta), skip_s=0.5 * every_s
        )
        reasons.append(det.reason)
        cycle |= bool(det.limit_cycle)
    return ImpulseRunResult(unstable, cycle, ratios, reasons, t, xh, np.asarray(r.F_a))


# -- the results file --------------------------------------------------------------------
class _Results:
    """results.json, rewritten atomically after every step."""

    def __init__(self, path: Path, data: dict[str, Any]) -> None:
        self.path = path
        self.data = data
        self.save()

    def save(self) -> None:
        tmp = self.path.with_suffix(".json.tmp")
        tmp.write_text(json.dumps(_finite(self.data), indent=1) + "\n")
        os.replace(tmp, self.path)

    def step(self, name: str) -> None:
        self.data["status"] = f"running: {name}"
        self.data.setdefault("steps", []).append(name)
        self.save()


def _finite(obj: Any) -> Any:
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, np.floating):
        return _finite(float(obj))
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, dict):
        return {str(k): _finite(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_finite(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _finite(obj.tolist())
    return obj


def load_results(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Read a demo ``results.json``.

    Raises
    ------
    FileNotFoundError, ValueError
        Missing file, not JSON, or another schema (the message says which).
    """
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"results file '{p}' does not exist; run `hapticrig demo` first")
    try:
        data = json.loads(p.read_text())
    except json.JSONDecodeError as exc:
        raise ValueError(f"{p}: not valid JSON ({exc})") from exc
    if data.get("schema") != RESULTS_SCHEMA:
        raise ValueError(
            f"{p}: schema must be '{RESULTS_SCHEMA}', got {data.get('schema')!r}; "
            "give the results.json a demo wrote"
        )
    return data


@dataclass(frozen=True)
class DemoResult:
    """Where the demo put things and how long it took [s]."""

    out_dir: Path
    report: Path
    results: Path
    gains: Path
    model: Path
    wall_s: float
    max_fig20_error: float


def run_demo(
    out_dir: str | os.PathLike[str] = "hapticrig-demo",
    *,
    quick: bool = False,
    trials: int = 4,
    progress: bool = True,
    margin: float = 0.8,
) -> DemoResult:
    """Identify, predict, validate, export and report (see the module docstring).

    Parameters
    ----------
    out_dir : path-like
        Output directory (created): results.json, model.json, gains.json, report/.
    quick : bool
        Fig. 20 subset n = 2, f0 in {30, 100} Hz and 2-trial identification.
    trials : int
        Identification trials (>= 2).
    progress : bool
        Progress bars on stderr.
    margin : float
        Fraction of the predicted limit the exported envelope allows.

    Returns
    -------
    DemoResult
    """
    from .identify import identify, make_excitation_options

    t_start = time.monotonic()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    grid = FIG20_QUICK if quick else FIG20
    res = _Results(
        out / "results.json",
        {
            "schema": RESULTS_SCHEMA,
            "status": "starting",
            "started_utc": datetime.now(UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
            "quick": quick,
            "device": DEMO_DEVICE,
            "fig20_settings": {k: list(v) for k, v in grid.items()} | {"td_s": FIG20_TD_S},
        },
    )
    try:
        # 1. identify
        res.step("identify")
        n_trials = 2 if quick else max(2, int(trials))
        with Progress("identify: excite and fit", total=1, enabled=progress) as bar:
            eo = make_excitation_options(
                trials=n_trials, duration=4.0 if quick else 6.0, force_noise=0.02
            )
            rep = identify(DEMO_DEVICE, objective="l2", excitation_options=eo)
            bar.advance()
        ident = rep.model("l2", name="phantom-identified")
        (out / "model.json").write_text(json.dumps(_finite(ident.to_dict()), indent=2) + "\n")
        from .experiments.trials import device_model

        truth = device_model(DEMO_DEVICE)
        res.data["identification"] = {
            "table": rep.to_json(),
            "model": ident.to_dict(),
            "truth": truth.to_dict(),
            "model_file": "model.json",
        }
        res.save()

        # 2. predict from the identified model with the software delay
        res.step("predict")
        pred_model = _with(ident, td_s=FIG20_TD_S)
        with Progress("predict: stiffest A1, B1, B2", total=1, enabled=progress) as bar:
            best = stiffest(pred_model, regions=("A1", "B1", "B2"), orders=(1, 2, 3), grid="paper")
            bar.advance()
        res.data["prediction"] = {
            "model_td_s": FIG20_TD_S,
            "stiffest": best.to_dict(),
        }
        res.save()

        # 3a. Fig. 20 ramps on the simulated device
        res.step("validate fig20")
        dev20 = f"{DEMO_DEVICE}?td={FIG20_TD_S}"
        v0 = 1.0
        opts = StabilityRampOptions(impulse_velocity_m_s=v0, rel_tol=2e-3)
        configs: list[tuple[float, float | None, int, list[tuple[float, int]]]] = []
        pairs = [(f, n) for f in grid["f0"] for n in grid["n"]]
        for B in grid["B"]:
            if B == 0.0:
                configs.append((0.0, None, 0, pairs))
            else:
                configs.extend((B, f, n, [(f, n)]) for f, n in pairs)
        rows: list[dict[str, Any]] = []
        res.data["fig20"] = {
            "device": dev20,
            "impulse_velocity_m_s": v0,
            "note": "B = 0: no velocity estimate or filter, measured once for every (f0, n)",
            "rows": rows,
        }
        with Progress("validate: Fig. 20 stability ramps", len(configs), enabled=progress) as bar:
            for B, f0, n, reps in configs:
                r = measure_uncoupled_k_max(dev20, B, f0, n, opts)
                pf = friction_corrected_boundary(pred_model, B, f0, n, v0).k_max_N_per_m
                pl = uncoupled_k_max(pred_model, B, f0, n)
                for f_rep, n_rep in reps:
                    rows.append(
                        {
                            "B": B,
                            "f0": f_rep,
                            "n": n_rep,
                            "simulated_n": n,
                            "measured_K_max": r.measured_K_max,
                            "bracket": list(r.bracket),
                            "trials": len(r.trials),
                            "predicted_identified_friction": pf,
                            "predicted_identified_linear": pl,
                            "predicted_true_friction": r.predicted_K_max_friction,
                            "relative_error": r.measured_K_max / pf - 1.0,
                        }
                    )
                res.save()
                bar.advance(note=f"B={B:g} f0={f0} n={n}")
        max_err = max(abs(r["relative_error"]) for r in rows)

        # 3b. Fig. 21 checks
        res.step("validate fig21")
        dev21 = f"{DEMO_DEVICE}?delta={FIG21_DELTA_M}&td=0"
        model21 = _with(ident, delta_m=FIG21_DELTA_M, td_s=0.0)
        f21, n21 = 30.0, 1
        Bs21 = (0.0, 0.2) if quick else (0.0, 0.1, 0.2, 0.4)
        Ks21 = (150.0, 350.0)
        fig21: dict[str, Any] = {
            "device": dev21,
            "f0": f21,
            "n": n21,
            "malicious": [],
            "uncoupled": [],
        }
        res.data["fig21"] = fig21
        Ks21_mal = (30.0, 150.0)
        fig21["malicious_histories"] = []
        total = len(Bs21) + len(Ks21) + len(Ks21_mal)
        with Progress("validate: Fig. 21 limit cycles", total, enabled=progress) as bar:
            for B in Bs21:
                o = find_malicious_onset(dev21, B, f21, n21, PrimedUser(), rel_tol=1e-2)
                p = malicious_k_max(model21, B, f21, n21)
                fig21["malicious"].append(
                    {
                        "B": B,
                        "measured_onset_K": o.onset_K,
                        "predicted_identified_K": p,
                        "relative_error": o.onset_K / p - 1.0,
                    }
                )
                res.save()
                bar.advance(note=f"malicious B={B:g}")
            for K in Ks21:
                lc = run_uncoupled_limit_cycle(dev21, K, 0.2, f21, n21, keep_record=True)
                t = np.asarray(lc.t)
                keep = t >= t[-1] - 0.2
                fig21["uncoupled"].append(
                    {
                        "K": K,
                        "B": 0.2,
                        "limit_cycle": lc.limit_cycle,
                        "amplitude_counts": lc.amplitude_counts,
                        "frequency_hz": lc.frequency_hz,
                        "reason": lc.reason,
                        "predicted_onset_identified_K": uncoupled_lc_k_max(model21, 0.2, f21, n21),
                        "t": t[keep].tolist(),
                        "F_a": np.asarray(lc.F_a)[keep].tolist(),
                    }
                )
                res.save()
                bar.advance(note=f"uncoupled K={K:g}")
            for K in Ks21_mal:
                mt = run_malicious_touch(dev21, K, 0.2, f21, n21, PrimedUser(), keep_record=True)
                t = np.asarray(mt.t)
                keep = t >= t[-1] - 0.2
                fig21["malicious_histories"].append(
                    {
                        "K": K,
                        "B": 0.2,
                        "limit_cycle": bool(mt.limit_cycle),
                        "predicted_onset_identified_K": malicious_k_max(model21, 0.2, f21, n21),
                        "t": t[keep].tolist(),
                        "F_a": np.asarray(mt.F_a)[keep].tolist(),
                    }
                )
                res.save()
                bar.advance(note=f"malicious K={K:g}")

        # 4. export the B1 envelope and run its gains
        res.step("export gains")
        with Progress("export: B1 envelope", total=1, enabled=progress) as bar:
            env = export_region_envelope(
                pred_model,
                "B1",
                margin=margin,
                provenance={"model_file": str(out / "model.json"), "identified_on": DEMO_DEVICE},
            )
            save_envelope(env, out / "gains.json")
            bar.advance()
        env = load_envelope(out / "gains.json")
        rec = env["recommended"]
        K1, B1, f1, n1 = rec["K_N_per_m"], rec["B_Ns_per_m"], rec["f0_Hz"], rec["n"]
        inside = check_gains(env, K1, B1, f1, n1)
        k_stab = uncoupled_k_max(pred_model, B1, f1, n1)
        over = check_gains(env, 1.3 * k_stab, B1, f1, n1)
        res.data["gains"] = {
            "file": "gains.json",
            "recommended": rec,
            "inside": inside.to_dict(),
            "stability_limit_at_recommended": k_stab,
            "over_1p3_refused": not over.inside,
            "over_1p3_violations": over.violations,
        }
        res.save()

        res.step("impulse run")
        with Progress("validate: B1 gains, 10 s with impulses", total=1, enabled=progress) as b:
            ir = run_with_impulses(dev20, K1, B1, f1, n1)
            b.advance()
        with Progress("validate: B1 gains, 10 s on the real-time loop", 1, enabled=progress) as b:
            from .runner import run_spring_damper

            loop = run_spring_damper(
                f"{dev20}&v0=0.3",
                K1,
                B1,
                f1,
                n1,
                duration_s=10.0,
                clock="lockstep",
                log_path=out / "b1-gains-loop.hrlog",
                log_header={"demo": "exported B1 gains after an impulse v0 = 0.3 m/s"},
            )
            b.advance()
        res.data["loop_run"] = {
            "device": f"{dev20}&v0=0.3",
            "log": "b1-gains-loop.hrlog",
            "reason": loop.reason,
            "message": loop.message,
            "ticks": loop.ticks,
            "brake_ticks": loop.summary.get("brake_ticks"),
        }
        res.data["impulse_run"] = {
            "device": dev20,
            "K": K1,
            "B": B1,
            "f0": f1,
            "n": n1,
            **ir.to_dict(),
        }
        res.data["status"] = "complete"
        res.data["wall_s"] = time.monotonic() - t_start
        res.save()
    except KeyboardInterrupt:
        res.data["status"] = f"interrupted during {res.data.get('steps', ['start'])[-1]}"
        res.data["wall_s"] = time.monotonic() - t_start
        res.save()
        try:
            write_report(out / "report", results=res.data)
        finally:
            raise
    with Progress("report: figures and page", total=1, enabled=progress) as bar:
        index = write_report(out / "report", results=res.data)
        bar.advance()
    return DemoResult(
        out,
        index,
        out / "results.json",
        out / "gains.json",
        out / "model.json",
        time.monotonic() - t_start,
        max_err,
    )


# -- the report --------------------------------------------------------------------------
def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _model_table(d: dict[str, Any], truth: dict[str, Any] | None) -> Any:
    from .report import Table

    rows = []
    for key, std, unit, label in (
        ("m_kg", "m_std_kg", "kg", "m"),
        ("b_Ns_per_m", "b_std_Ns_per_m", "Ns/m", "b"),
        ("c_N", "c_std_N", "N", "c"),
    ):
        row = [label, unit, float(d.get(key, math.nan)), float(d.get(std) or math.nan)]
        row.append(float(truth[key]) if truth else "-")
        rows.append(row)
    rows.append(["delta", "m", float(d["delta_m"]), "-", float(truth["delta_m"]) if truth else "-"])
    rows.append(["T", "s", float(d["T_s"]), "-", float(truth["T_s"]) if truth else "-"])
    return Table(
        ["parameter", "unit", "identified", "std over trials", "true (Table IV)"],
        rows,
        caption="Identified model",
    )


def _plot_model(d: dict[str, Any], truth: dict[str, Any] | None, path: Path) -> Path:
    plt = _pyplot()
    fig, axes = plt.subplots(1, 3, figsize=(9, 2.8))
    for ax, (key, std, label) in zip(
        axes,
        (
            ("m_kg", "m_std_kg", "m [kg]"),
            ("b_Ns_per_m", "b_std_Ns_per_m", "b [Ns/m]"),
            ("c_N", "c_std_N", "c [N]"),
        ),
        strict=True,
    ):
        s = float(d.get(std) or 0.0)
        ax.errorbar([0], [float(d[key])], yerr=[2 * s], fmt="o", capsize=4, label="identified ±2σ")
        if truth:
            ax.axhline(float(truth[key]), color="k", ls="--", lw=1, label="true")
        ax.set_xticks([])
        ax.set_title(label)
        ax.grid(True, alpha=0.3)
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _plot_regions(model: DeviceModel, env: dict[str, Any], path: Path) -> Path:
    """K-B boundaries at the recommended (f0, n) with the envelope's gains marked."""
    from .analysis.boundaries import boundary_curves

    plt = _pyplot()
    rec = env.get("recommended") or {}
    f0 = rec.get("f0_Hz") or env["regions"][0]["f0_Hz"][0]
    n = int(rec.get("n") or env["regions"][0]["n"])
    B_top = max(2.0, 1.5 * float(rec.get("B_Ns_per_m", 1.0)))
    Bs = np.linspace(0.0, B_top, 30)
    c = boundary_curves(model, f0, n, Bs)
    fig, ax = plt.subplots(figsize=(6.5, 4.2))
    ax.plot(c.uncoupled_stability, Bs, "k-", label="uncoupled stability (21)")
    ax.plot(c.sampled_data_passivity, Bs, "b--", label="passivity (13)")
    ax.plot(c.quantization_passivity, Bs, "g-", label="quantization passivity (44)")
    ax.plot(c.malicious_touch, Bs, "m-.", label="no malicious LC (52)")
    for r in env["regions"]:
        if r["n"] == n and r["f0_Hz"][0] <= f0 <= r["f0_Hz"][1]:
            b0, b1 = r["B_Ns_per_m"]
            ax.fill_betweenx([b0, b1], 0, r["K_N_per_m"][1], color="tab:orange", alpha=0.25)
    if rec:
        ax.plot(rec["K_N_per_m"], rec["B_Ns_per_m"], "r*", ms=14, label="exported gains")
        ax.plot(rec["stiffest_K_N_per_m"], rec["B_Ns_per_m"], "rx", ms=9, label="stiffest B1")
    top = np.nanmax(np.where(np.isfinite(c.uncoupled_stability), c.uncoupled_stability, np.nan))
    ax.set_xlim(0, 1.1 * float(top))
    ax.set_xlabel("K [N/m]")
    ax.set_ylabel("B [Ns/m]")
    ax.set_title(f"K-B regions, f0 = {f0:.4g} Hz, n = {n} (shaded: envelope cells)", fontsize=9)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _plot_fig20(fig20: dict[str, Any], path: Path) -> Path:
    """Fig. 20: measured K_max (circles) against the identified-model predictions at the
    same settings (friction-corrected: dashed with crosses; Inequality (21): thin line)."""
    plt = _pyplot()
    rows = fig20["rows"]
    orders = sorted({r["n"] for r in rows})
    cutoffs = sorted({r["f0"] for r in rows})
    fig, axes = plt.subplots(1, len(orders), figsize=(4.2 * len(orders), 3.8), squeeze=False)
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for ax, n in zip(axes[0], orders, strict=True):
        for i, f0 in enumerate(cutoffs):
            col = colours[i % len(colours)]
            pts = sorted((r for r in rows if r["n"] == n and r["f0"] == f0), key=lambda r: r["B"])
            if not pts:
                continue
            B = [r["B"] for r in pts]
            ax.plot(B, [r["predicted_identified_linear"] for r in pts], "-", color=col, lw=0.8)
            ax.plot(B, [r["predicted_identified_friction"] for r in pts], "x--", color=col)
            ax.plot(
                B,
                [r["measured_K_max"] for r in pts],
                "o",
                color=col,
                mfc="none",
                label=f"f0 = {f0:g} Hz",
            )
        ax.set_title(f"n = {n}")
        ax.set_xlabel("B [Ns/m]")
        ax.set_ylabel("K_max [N/m]")
        ax.grid(True, alpha=0.3)
    ax0 = axes[0][0]
    ax0.plot([], [], "k-", lw=0.8, label="(21), identified model")
    ax0.plot([], [], "kx--", label="friction-corrected, identified")
    ax0.plot([], [], "ko", mfc="none", label="measured")
    ax0.legend(fontsize=7)
    fig.suptitle(
        f"Uncoupled stability boundaries on {fig20['device']} "
        f"(impulse v0 = {fig20['impulse_velocity_m_s']:g} m/s)",
        fontsize=9,
    )
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _plot_fig21(model: DeviceModel, fig21: dict[str, Any], path: Path) -> Path:
    from .experiments.plotting import plot_quantization_boundaries

    mal = [(r["B"], r["measured_onset_K"]) for r in fig21["malicious"]]
    fig = plot_quantization_boundaries(model, fig21["f0"], fig21["n"], malicious=mal, path=path)
    _pyplot().close(fig)
    return path


def _plot_histories(items: list[dict[str, Any]], path: Path, title: str) -> Path:
    from .experiments.plotting import plot_force_histories

    rs = [
        SimpleNamespace(**{k: (np.asarray(v) if k in ("t", "F_a") else v) for k, v in it.items()})
        for it in items
    ]
    fig = plot_force_histories(rs, path, window_s=0.1, title=title)
    _pyplot().close(fig)
    return path


def _plot_impulse_run(ir: dict[str, Any], path: Path) -> Path:
    plt = _pyplot()
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(8, 4), sharex=True)
    a1.plot(ir["t"], 1e3 * np.asarray(ir["x_hat"], dtype=float), lw=0.8)
    a1.set_ylabel("x_hat [mm]")
    a2.plot(ir["t"], ir["F_a"], lw=0.8)
    a2.set_ylabel("F_a [N]")
    a2.set_xlabel("t [s]")
    verdict = "unstable" if ir["unstable"] else "stable"
    cyc = "limit cycle" if ir["limit_cycle"] else "no limit cycle"
    a1.set_title(
        f"B1 gains K = {ir['K']:.4g} N/m, B = {ir['B']:.3g}, f0 = {ir['f0']:.3g} Hz, "
        f"n = {ir['n']}: {verdict}, {cyc}",
        fontsize=9,
    )
    for a in (a1, a2):
        a.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def write_report(
    out_dir: str | os.PathLike[str],
    *,
    results: dict[str, Any] | None = None,
    model: DeviceModel | None = None,
    gains: dict[str, Any] | None = None,
    extra_sections: Sequence[Any] = (),
) -> Path:
    """Write the HTML report; returns the path of ``index.html``.

    Parameters
    ----------
    out_dir : path-like
        Directory of the page (created; figures under ``figures/``).
    results : dict, optional
        A demo ``results.json`` (see :func:`load_results`); supplies the model,
        the measurements and the time histories.
    model : DeviceModel, optional
        Identified model (default: the results' one).
    gains : dict, optional
        A loaded envelope (default: the results' ``gains.json`` beside it, if any).
    extra_sections : sequence of hapticrig.report.Section
        Appended after the rest (e.g. a sweep's atlas, ``hapticrig report --sweep``).

    Raises
    ------
    ValueError
        When none of results, model or gains is given.
    """
    from .report import Figure, Report, Section, Table

    if results is None and model is None and gains is None and not extra_sections:
        raise ValueError(
            "report needs --results, --model or --gains (e.g. --results "
            "hapticrig-demo/results.json)"
        )
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    work = out / "_png"
    work.mkdir(exist_ok=True)
    res = results or {}
    ident = res.get("identification", {})
    truth = ident.get("truth")
    if model is None and ident.get("model"):
        model = DeviceModel.from_dict(ident["model"], source="results.json")
    if gains is None and res.get("gains"):
        gpath = Path(res.get("_dir", out.parent)) / res["gains"]["file"]
        if gpath.is_file():
            gains = load_envelope(gpath)
    report = Report("hapticrig: identify, predict, validate, export")
    status = res.get("status", "no demo results")
    report.add(
        Section(
            "Run",
            paragraphs=[f"Status: {status}.", f"Device: {res.get('device', '-')}."]
            + ([f"Wall time: {res['wall_s']:.1f} s."] if res.get("wall_s") is not None else []),
        )
    )
    if model is not None:
        md = model.to_dict()
        sec = Section("Identified model", tables=[_model_table(md, truth)])
        sec.figures.append(
            Figure(
                _plot_model(md, truth, work / "model.png"),
                "identified m, b, c with ±2σ over trials; dashed: truth",
            )
        )
        report.add(sec)
    pred_model = None
    if model is not None:
        pred_model = _with(model, td_s=float(res.get("prediction", {}).get("model_td_s", model.td)))
    if res.get("prediction"):
        st = res["prediction"]["stiffest"]["regions"]
        rows = [
            [
                k,
                v["K_max"],
                v["B"],
                v["f0"] if v["f0"] is not None else "-",
                v["n"] if v["n"] is not None else "-",
                v["binding"],
            ]
            for k, v in st.items()
        ]
        report.add(
            Section(
                "Stiffest gains per region (identified model, td = 5 ms, Table I grid)",
                tables=[
                    Table(
                        ["region", "K_max [N/m]", "B [Ns/m]", "f0 [Hz]", "n", "binding"],
                        rows,
                        caption="Stiffest gains",
                    )
                ],
            )
        )
    if gains is not None and pred_model is not None:
        gm = DeviceModel.from_dict(gains["device_model"], source="gains.json")
        rec = gains.get("recommended", {})
        sec = Section("Exported gains envelope")
        sec.paragraphs.append(
            f"{len(gains['regions'])} regions, margin {gains['margin']}, criterion "
            f"{gains['criterion']}, model {gains['model_hash'][:19]}."
        )
        if rec:
            sec.tables.append(
                Table(
                    ["region", "K [N/m]", "B [Ns/m]", "f0 [Hz]", "n", "stiffest K [N/m]"],
                    [
                        [
                            rec["region"],
                            rec["K_N_per_m"],
                            rec["B_Ns_per_m"],
                            rec["f0_Hz"],
                            rec["n"],
                            rec["stiffest_K_N_per_m"],
                        ]
                    ],
                    caption="Recommended (exported) gains",
                )
            )
        sec.figures.append(
            Figure(
                _plot_regions(gm, gains, work / "regions.png"),
                "K-B boundaries with the exported gains marked",
            )
        )
        g = res.get("gains", {})
        if g:
            sec.paragraphs.append(
                "1.3 x the predicted stability boundary "
                f"({1.3 * g['stability_limit_at_recommended']:.4g} N/m) is "
                + ("refused: " if g["over_1p3_refused"] else "NOT refused: ")
                + "; ".join(g["over_1p3_violations"])
            )
        report.add(sec)
    if res.get("fig20", {}).get("rows") and pred_model is not None:
        f20 = res["fig20"]
        rows = [
            [
                r["B"],
                r["f0"],
                r["n"],
                r["measured_K_max"],
                r["predicted_identified_friction"],
                r["predicted_identified_linear"],
                f"{100 * r['relative_error']:+.2f} %",
            ]
            for r in f20["rows"]
        ]
        worst = max(abs(r["relative_error"]) for r in f20["rows"])
        report.add(
            Section(
                "Uncoupled stability: predicted (identified model) vs measured (Fig. 20)",
                paragraphs=[
                    f"Device {f20['device']}, impulse v0 = {f20['impulse_velocity_m_s']} m/s. "
                    f"{f20['note']}. Largest disagreement {100 * worst:.2f} %."
                ],
                tables=[
                    Table(
                        [
                            "B [Ns/m]",
                            "f0 [Hz]",
                            "n",
                            "measured K_max",
                            "predicted (friction)",
                            "predicted (21)",
                            "error",
                        ],
                        rows,
                        caption="Fig. 20 agreement",
                    )
                ],
                figures=[
                    Figure(
                        _plot_fig20(f20, work / "fig20.png"),
                        "curves: identified-model predictions; circles: measured",
                    )
                ],
            )
        )
    if res.get("fig21", {}).get("malicious") and model is not None:
        f21 = res["fig21"]
        m21 = _with(model, delta_m=FIG21_DELTA_M, td_s=0.0)
        rows = [
            [
                r["B"],
                r["measured_onset_K"],
                r["predicted_identified_K"],
                f"{100 * r['relative_error']:+.2f} %",
            ]
            for r in f21["malicious"]
        ]
        sec = Section(
            "Quantization limit cycles: predicted vs measured (Fig. 21)",
            paragraphs=[f"Device {f21['device']}, f0 = {f21['f0']} Hz, n = {f21['n']}."],
            tables=[
                Table(
                    ["B [Ns/m]", "measured onset K", "predicted (52)", "error"],
                    rows,
                    caption="Fig. 21 malicious-touch onsets",
                )
            ],
            figures=[
                Figure(
                    _plot_fig21(m21, f21, work / "fig21.png"),
                    "onsets (52), (53) from the identified model; circles: measured",
                )
            ],
        )
        if f21.get("uncoupled"):
            sec.tables.append(
                Table(
                    ["K [N/m]", "B [Ns/m]", "limit cycle", "amplitude [counts]", "(53) onset K"],
                    [
                        [
                            u["K"],
                            u["B"],
                            u["limit_cycle"],
                            u["amplitude_counts"],
                            u["predicted_onset_identified_K"],
                        ]
                        for u in f21["uncoupled"]
                    ],
                    caption="Uncoupled limit-cycle trials",
                )
            )
            sec.figures.append(
                Figure(
                    _plot_histories(
                        f21["uncoupled"],
                        work / "histories.png",
                        "uncoupled, last 0.1 s of actuator force",
                    ),
                    "uncoupled limit-cycle trials: time histories",
                )
            )
        if f21.get("malicious_histories"):
            sec.tables.append(
                Table(
                    ["K [N/m]", "B [Ns/m]", "limit cycle", "(52) onset K"],
                    [
                        [u["K"], u["B"], u["limit_cycle"], u["predicted_onset_identified_K"]]
                        for u in f21["malicious_histories"]
                    ],
                    caption="Primed malicious-touch trials",
                )
            )
            sec.figures.append(
                Figure(
                    _plot_histories(
                        f21["malicious_histories"],
                        work / "malicious.png",
                        "primed malicious touch, last 0.1 s of actuator force",
                    ),
                    "malicious-touch limit-cycle time histories (Fig. 21(b))",
                )
            )
        report.add(sec)
    if res.get("loop_run"):
        lr = res["loop_run"]
        report.add(
            Section(
                "Exported B1 gains on the real-time loop",
                tables=[
                    Table(
                        ["device", "reason", "ticks", "brake ticks", "log"],
                        [[lr["device"], lr["reason"], lr["ticks"], lr["brake_ticks"], lr["log"]]],
                        caption="Loop run (10 s, lockstep clock, safety interlocks on)",
                    )
                ],
            )
        )
    if res.get("impulse_run"):
        ir = res["impulse_run"]
        report.add(
            Section(
                "Exported B1 gains: 10 s with impulses",
                paragraphs=[
                    f"unstable: {ir['unstable']}, limit cycle: {ir['limit_cycle']}; decay "
                    "ratios per impulse: " + ", ".join(f"{x:.3g}" for x in ir["decay_ratios"])
                ],
                figures=[
                    Figure(
                        _plot_impulse_run(ir, work / "impulses.png"),
                        "position and force, an impulse every 2 s",
                    )
                ],
            )
        )
    for extra in extra_sections:  # hapticrig report --sweep (issue 17)
        report.add(extra)
    return report.write(out)
