"""The three jobs end to end: identify, predict and validate, export safe gains, report.

:func:`run_demo` does what ``hapticrig demo`` prints, and only orchestrates: each
step calls the module that owns it and stores its typed result
(:mod:`hapticrig.report.results`) in ``results.json``, rewritten after every step
so an interrupted run keeps what it measured (``status`` says where it stopped).

1. **Identify** ``sim://phantom`` (Table IV truth) from a few chirp trials with a
   little actuator noise (l2 objective; :mod:`hapticrig.identify`).
2. **Predict** from the *identified* model with the 5 ms software delay: the
   stiffest A1, B1, B2 gains on the Table I grid (:func:`hapticrig.analysis.stiffest`).
3. **Validate** on the simulated device: the Fig. 20 stability ramps (f0 in
   {20, 30, 50, 100} Hz, n in {1, 2, 3}, B in {0, 0.5, 1} Ns/m; B = 0 has no filter
   and is measured once) and the Fig. 21 checks with a 1.5 mm quantizer
   (:mod:`hapticrig.experiments`).
4. **Export** the B1 envelope (:func:`hapticrig.envelope_export.export_region_envelope`),
   check that 1.3 x the predicted stability boundary is refused, run the
   recommended gains for 10 s under impulses
   (:func:`hapticrig.experiments.impulse_run.run_with_impulses`) and for 10 s on the
   real-time loop (lockstep clock, safety interlocks on, every tick logged).
5. **Report**: the HTML page (:func:`hapticrig.report.write_report`).

``quick=True`` runs a documented subset (n = 2, f0 in {30, 100} Hz) for tests.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path

from . import report as rp
from ._core import DeviceModel
from .analysis.quantization import malicious_k_max, uncoupled_lc_k_max
from .analysis.search import stiffest
from .analysis.stability import uncoupled_k_max
from .device import DeviceSpec
from .envelope import check_gains, load_envelope, save_envelope
from .envelope_export import export_region_envelope
from .experiments import (
    PrimedUser,
    StabilityRampOptions,
    find_malicious_onset,
    friction_corrected_boundary,
    measure_uncoupled_k_max,
    run_malicious_touch,
    run_uncoupled_limit_cycle,
)
from .experiments.impulse_run import run_with_impulses
from .identify import identify, make_excitation_options
from .jsonsafe import dumps
from .progress import Progress
from .runner import run_spring_damper
from .version import __version__

__all__ = ["DEMO_DEVICE", "FIG20", "FIG20_QUICK", "DemoResult", "run_demo"]

DEMO_DEVICE = DeviceSpec.parse("sim://phantom")
FIG20_TD_S = 0.005
FIG20 = {"B": (0.0, 0.5, 1.0), "f0": (20.0, 30.0, 50.0, 100.0), "n": (1, 2, 3)}
FIG20_QUICK = {"B": (0.0, 0.5, 1.0), "f0": (30.0, 100.0), "n": (2,)}
FIG20_IMPULSE_M_S = 1.0
FIG21_DELTA_M = 0.0015
FIG21 = {"f0": 30.0, "n": 1, "B": (0.0, 0.1, 0.2, 0.4), "B_quick": (0.0, 0.2)}
FIG21_TRIAL_B = 0.2
FIG21_UNCOUPLED_K = (150.0, 350.0)
FIG21_MALICIOUS_K = (30.0, 150.0)
HISTORY_S = 0.2
LOOP_RUN_S = 10.0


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


def _with(model: DeviceModel, **fields: float) -> DeviceModel:
    return DeviceModel.from_dict(model.to_dict() | fields, source="demo")


def _tail(r, keep_s: float = HISTORY_S) -> tuple[list[float], list[float]]:
    t = list(r.t)
    start = next(i for i, x in enumerate(t) if x >= t[-1] - keep_s)
    return t[start:], list(r.F_a)[start:]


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
        Fraction of the predicted limit the exported envelope allows, in (0, 1].
    """
    t_start = time.monotonic()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    grid = FIG20_QUICK if quick else FIG20
    res = rp.DemoResults(
        device=DEMO_DEVICE.text,
        quick=quick,
        started_utc=datetime.now(UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
        version=__version__,
        fig20_settings={k: list(v) for k, v in grid.items()} | {"td_s": FIG20_TD_S},
    )
    path = out / "results.json"

    def step(name: str) -> None:
        res.step(name)
        res.save(path)

    try:
        step("identify")
        with Progress("identify: excite and fit", total=1, enabled=progress) as bar:
            eo = make_excitation_options(
                trials=2 if quick else max(2, int(trials)),
                duration_s=4.0 if quick else 6.0,
                force_noise_N=0.02,
            )
            rep = identify(DEMO_DEVICE.uri, objective="l2", excitation_options=eo)
            bar.advance()
        ident = rep.model("l2", name="phantom-identified")
        (out / "model.json").write_text(dumps(ident.to_dict(), indent=2) + "\n")
        truth = DEMO_DEVICE.model().to_dict() if DEMO_DEVICE.simulated else None
        res.identification = rp.Identification(ident.to_dict(), truth, rep.to_json())

        step("predict")
        pred_model = _with(ident, td_s=FIG20_TD_S)
        with Progress("predict: stiffest A1, B1, B2", total=1, enabled=progress) as bar:
            best = stiffest(pred_model, regions=("A1", "B1", "B2"), orders=(1, 2, 3), grid="paper")
            bar.advance()
        res.prediction = rp.Prediction(FIG20_TD_S, best.to_dict())

        step("validate fig20")
        dev20 = DEMO_DEVICE.with_keys({"td": FIG20_TD_S})
        opts = StabilityRampOptions(impulse_velocity_m_s=FIG20_IMPULSE_M_S, rel_tol=2e-3)
        pairs = [(f, n) for f in grid["f0"] for n in grid["n"]]
        # B = 0: no velocity estimate, so no filter: one measurement for every (f0, n)
        configs = [(B, f, n, [(f, n)]) for B in grid["B"] if B != 0.0 for f, n in pairs]
        if 0.0 in grid["B"]:
            configs.insert(0, (0.0, None, 0, pairs))
        res.fig20 = rp.Fig20(
            dev20.text,
            FIG20_IMPULSE_M_S,
            "B = 0: no velocity estimate or filter, measured once for every (f0, n)",
        )
        with Progress("validate: Fig. 20 stability ramps", len(configs), enabled=progress) as bar:
            for B, f0, n, reps in configs:
                r = measure_uncoupled_k_max(dev20.uri, B, f0, n, opts)
                pf = friction_corrected_boundary(pred_model, B, f0, n, FIG20_IMPULSE_M_S)
                pl = uncoupled_k_max(pred_model, B, f0, n)
                res.fig20.rows.extend(
                    rp.Fig20Row(
                        B,
                        f_rep,
                        n_rep,
                        n,
                        r.measured_K_max,
                        list(r.bracket),
                        len(r.trials),
                        pf.k_max_N_per_m,
                        pl,
                        r.predicted_K_max_friction,
                        r.measured_K_max / pf.k_max_N_per_m - 1.0,
                    )
                    for f_rep, n_rep in reps
                )
                res.save(path)
                bar.advance(note=f"B={B:g} f0={f0} n={n}")

        step("validate fig21")
        dev21 = DEMO_DEVICE.with_keys({"delta": FIG21_DELTA_M, "td": 0.0})
        model21 = _with(ident, delta_m=FIG21_DELTA_M, td_s=0.0)
        f21, n21, b_t = FIG21["f0"], FIG21["n"], FIG21_TRIAL_B
        res.fig21 = fig21 = rp.Fig21(dev21.text, f21, n21, FIG21_DELTA_M, 0.0)
        Bs21 = FIG21["B_quick"] if quick else FIG21["B"]
        total = len(Bs21) + len(FIG21_UNCOUPLED_K) + len(FIG21_MALICIOUS_K)
        with Progress("validate: Fig. 21 limit cycles", total, enabled=progress) as bar:
            for B in Bs21:
                o = find_malicious_onset(dev21.uri, B, f21, n21, PrimedUser(), rel_tol=1e-2)
                p = malicious_k_max(model21, B, f21, n21)
                fig21.malicious.append(rp.MaliciousOnset(B, o.onset_K, p, o.onset_K / p - 1.0))
                res.save(path)
                bar.advance(note=f"malicious B={B:g}")
            lc_onset = uncoupled_lc_k_max(model21, b_t, f21, n21)
            for K in FIG21_UNCOUPLED_K:
                lc = run_uncoupled_limit_cycle(dev21.uri, K, b_t, f21, n21, keep_record=True)
                t, F_a = _tail(lc)
                fig21.uncoupled.append(
                    rp.ForceHistory(
                        K,
                        b_t,
                        bool(lc.limit_cycle),
                        lc_onset,
                        t,
                        F_a,
                        lc.amplitude_counts,
                        lc.frequency_hz,
                        lc.reason,
                    )
                )
                res.save(path)
                bar.advance(note=f"uncoupled K={K:g}")
            mal_onset = malicious_k_max(model21, b_t, f21, n21)
            for K in FIG21_MALICIOUS_K:
                mt = run_malicious_touch(
                    dev21.uri, K, b_t, f21, n21, PrimedUser(), keep_record=True
                )
                t, F_a = _tail(mt)
                fig21.malicious_histories.append(
                    rp.ForceHistory(K, b_t, bool(mt.limit_cycle), mal_onset, t, F_a)
                )
                res.save(path)
                bar.advance(note=f"malicious K={K:g}")

        step("export gains")
        with Progress("export: B1 envelope", total=1, enabled=progress) as bar:
            prov = {"model_file": str(out / "model.json"), "identified_on": DEMO_DEVICE.text}
            env = export_region_envelope(pred_model, "B1", margin=margin, provenance=prov)
            save_envelope(env, out / "gains.json")
            bar.advance()
        env = load_envelope(out / "gains.json")
        rec = env["recommended"]
        K1, B1, f1, n1 = rec["K_N_per_m"], rec["B_Ns_per_m"], rec["f0_Hz"], rec["n"]
        k_stab = uncoupled_k_max(pred_model, B1, f1, n1)
        over = check_gains(env, 1.3 * k_stab, B1, f1, n1)
        res.gains = rp.GainsCheck(
            "gains.json",
            rec,
            check_gains(env, K1, B1, f1, n1).to_dict(),
            k_stab,
            not over.inside,
            list(over.violations),
        )

        step("impulse run")
        with Progress("validate: B1 gains, 10 s with impulses", total=1, enabled=progress) as b:
            ir = run_with_impulses(dev20, K1, B1, f1, n1)
            b.advance()
        res.impulse_run = rp.ImpulseRun(dev20.text, K1, B1, f1, n1, **ir.to_dict())
        with Progress("validate: B1 gains, 10 s on the real-time loop", 1, enabled=progress) as b:
            dev_loop = dev20.with_keys({"v0": 0.3})
            loop = run_spring_damper(
                dev_loop.uri,
                K1,
                B1,
                f1,
                n1,
                duration_s=LOOP_RUN_S,
                clock="lockstep",
                log_path=out / "b1-gains-loop.hrlog",
                log_header={
                    "demo": "exported B1 gains after an impulse v0 = 0.3 m/s",
                    "hapticrig_version": __version__,
                },
            )
            b.advance()
        res.loop_run = rp.LoopRun(
            dev_loop.text,
            "b1-gains-loop.hrlog",
            loop.reason,
            loop.message,
            int(loop.ticks),
            loop.summary.get("brake_ticks"),
            LOOP_RUN_S,
        )
        res.status = "complete"
    except KeyboardInterrupt:
        res.status = f"interrupted during {res.steps[-1] if res.steps else 'start'}"
        raise
    finally:
        # also after Ctrl-C: the partial results and a partial report
        res.wall_s = time.monotonic() - t_start
        res.save(path)
        res.directory = out
        with Progress("report: figures and page", total=1, enabled=progress) as bar:
            index = rp.write_report(out / "report", results=res)
            bar.advance()
    return DemoResult(
        out,
        index,
        path,
        out / "gains.json",
        out / "model.json",
        time.monotonic() - t_start,
        res.fig20.max_abs_error,
    )
