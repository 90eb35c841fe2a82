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
   and is measured once) and the Fig. 21 checks with a 1.5 mm quantizer, each
   experiment and its prediction taken from the registry
   (:func:`hapticrig.experiments.registry.experiment`).
4. **Export** the B1 envelope (:func:`hapticrig.envelope_export.export_region_envelope`),
   check that 1.3 x the predicted stability boundary is refused, run the
   recommended gains for 10 s under impulses (the ``impulse-run`` experiment) and
   for 10 s on the real-time loop after the impulse as a force pulse
   (:func:`hapticrig.loop.run_law`: safety monitor on, every tick logged).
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
from .analysis.search import stiffest
from .analysis.stability import uncoupled_k_max
from .device import DeviceSpec
from .envelope import load_envelope, save_envelope
from .envelope_export import export_region_envelope
from .experiments.paper_checks import (
    device_serial,
    fig20_ramps,
    fig20_settings,
    fig21_checks,
    run_in_envelope,
)
from .experiments.registry import Setting, experiment
from .identify import identify, make_excitation_options
from .jsonsafe import dumps
from .progress import Progress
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
LOOP_IMPULSE_M_S = 0.3
LOOP_LOG = "b1-gains-loop.hrlog"
FIG20_NOTE = "B = 0: no velocity estimate or filter, measured once for every (f0, n)"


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


def run_demo(
    out_dir: str | os.PathLike[str] = "hapticrig-demo",
    *,
    quick: bool = False,
    identify_trials: int = 4,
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
    identify_trials : int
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
                trials=2 if quick else max(2, int(identify_trials)),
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
        regions = {k: rp.RegionGains.from_optimum(v) for k, v in best.regions.items()}
        res.prediction = rp.Prediction(FIG20_TD_S, regions, best.elapsed_s)

        step("validate fig20")
        dev20 = DEMO_DEVICE.with_keys({"td": FIG20_TD_S})
        res.fig20 = rp.Fig20(dev20.text, FIG20_IMPULSE_M_S, FIG20_NOTE)
        ramps = fig20_ramps(
            dev20, pred_model, grid, impulse_velocity_m_s=FIG20_IMPULSE_M_S, rel_tol=2e-3
        )
        with Progress(
            "validate: Fig. 20 stability ramps", len(fig20_settings(grid)), enabled=progress
        ) as bar:
            for m in ramps:
                res.fig20.add(m)
                res.save(path)
                bar.advance(note=m.setting.describe())

        step("validate fig21")
        dev21 = DEMO_DEVICE.with_keys({"delta": FIG21_DELTA_M, "td": 0.0})
        model21 = _with(ident, delta_m=FIG21_DELTA_M, td_s=0.0)
        res.fig21 = fig21 = rp.Fig21(dev21.text, FIG21["f0"], FIG21["n"], FIG21_DELTA_M, 0.0)
        Bs21 = FIG21["B_quick"] if quick else FIG21["B"]
        total = len(Bs21) + len(FIG21_UNCOUPLED_K) + len(FIG21_MALICIOUS_K)
        checks = fig21_checks(
            dev21, model21, f0=FIG21["f0"], n=FIG21["n"], onset_B=Bs21, trial_B=FIG21_TRIAL_B,
            uncoupled_K=FIG21_UNCOUPLED_K, malicious_K=FIG21_MALICIOUS_K,
        )  # fmt: skip
        with Progress("validate: Fig. 21 limit cycles", total, enabled=progress) as bar:
            for c in checks:
                fig21.add(c, keep_s=HISTORY_S)
                res.save(path)
                bar.advance(note=f"{c.kind} {c.setting.describe()}")

        step("export gains")
        # the envelope is for the device the gains run on: the Phantom with the 5 ms
        # software delay, a simulated device of its own serial
        serial = device_serial(dev20)
        with Progress("export: B1 envelope", total=1, enabled=progress) as bar:
            prov = {"identified_on": DEMO_DEVICE.text, "validated_on": dev20.text}
            env = export_region_envelope(
                pred_model, "B1", margin=margin, provenance=prov, device_serial=serial,
                model_file=out / "model.json",
            )  # fmt: skip
            save_envelope(env, out / "gains.json")
            bar.advance()
        env = load_envelope(out / "gains.json")
        rec = env["recommended"]
        K1, B1, f1, n1 = rec["K_N_per_m"], rec["B_Ns_per_m"], rec["f0_Hz"], rec["n"]
        k_stab = uncoupled_k_max(pred_model, B1, f1, n1)
        res.gains = rp.GainsCheck.from_envelope(env, "gains.json", k_stab, serial)

        step("impulse run")
        impulses = experiment("impulse-run")
        with Progress("validate: B1 gains, 10 s with impulses", total=1, enabled=progress) as b:
            ir = impulses.run(dev20, Setting(B1, f1, n1, K1), impulses.options(), None, True)
            b.advance()
        res.impulse_run = rp.ImpulseRun.from_dict(
            {"device": dev20.text, **ir.to_dict()}, "impulse run"
        )
        with Progress("validate: B1 gains, 10 s on the real-time loop", 1, enabled=progress) as b:
            # the Section VI impulse as the force pulse every device gets (J = m v0)
            run = run_in_envelope(
                dev20, env, K=K1, B=B1, f0=f1, n=n1, impulse_Ns=float(ident.m) * LOOP_IMPULSE_M_S,
                duration_s=LOOP_RUN_S, log_path=out / LOOP_LOG,
                log_header={"demo": "exported B1 gains after an impulse"},
            )  # fmt: skip
            b.advance()
        sm = run.summary
        res.loop_run = rp.LoopRun(
            dev20.text, LOOP_LOG, sm.reason, sm.message, sm.ticks, sm.brake_ticks, LOOP_RUN_S
        )
        res.status = "complete"
    except KeyboardInterrupt:
        res.status = f"interrupted during {res.steps[-1] if res.steps else 'start'}"
        raise
    except Exception as exc:
        res.status = f"failed during {res.steps[-1] if res.steps else 'start'}: {exc}"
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
