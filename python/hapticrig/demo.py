"""The three jobs end to end: identify, predict and validate, export safe gains, report.

:func:`run_demo` does what ``hapticrig demo`` prints, and only orchestrates: each
step calls the module that owns it and stores its typed result
(:mod:`hapticrig.report.results`) in ``results.json``, rewritten after every step
so an interrupted run keeps what it measured (``status`` says where it stopped).

1. **Identify** ``sim://phantom`` (Table IV truth) from a few chirp trials with a
   little actuator noise (l2 objective; :mod:`hapticrig.identify`).
2. **Predict** from the *identified* model with the 5 ms software delay: the
   stiffest A1, B1, B2 gains on the Table I grid (:func:`hapticrig.analysis.stiffest`).
3. **Validate** on the simulated device: the Fig. 20 stability ramps and the
   Fig. 21 checks with a 1.5 mm quantizer, as planned in
   :mod:`hapticrig.experiments.paper_checks` (each experiment and its prediction
   from the registry).
4. **Export** the B1 envelope (:func:`hapticrig.envelope_export.export_region_envelope`),
   check that 1.3 x the predicted stability boundary is refused, run the
   recommended gains for 10 s under impulses (the ``impulse-run`` experiment) and
   for 10 s on the real-time loop after the impulse as a force pulse
   (:func:`hapticrig.loop.run_law`: safety monitor on, every tick logged).
5. **Report**: the HTML page (:func:`hapticrig.report.write_report`).

``quick=True`` runs the plans' documented subsets for tests.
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
    Fig20Plan,
    Fig21Plan,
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

__all__ = ["DEMO_DEVICE", "DemoResult", "run_demo"]

DEMO_DEVICE = DeviceSpec.parse("sim://phantom")
HISTORY_S = 0.2  # force history kept per Fig. 21 trial [s]
LOOP_RUN_S = 10.0
LOOP_IMPULSE_M_S = 0.3
LOOP_LOG = "b1-gains-loop.hrlog"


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
        The Fig. 20/21 plans' quick subsets and 2-trial identification.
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
    plan20, plan21 = (Fig20Plan.quick(), Fig21Plan.quick()) if quick else (Fig20Plan(), Fig21Plan())
    res = rp.DemoResults(
        device=DEMO_DEVICE.text,
        quick=quick,
        started_utc=datetime.now(UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
        version=__version__,
        fig20_settings={k: list(v) for k, v in plan20.grid().items()} | {"td_s": plan20.td_s},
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
        pred_model = _with(ident, td_s=plan20.td_s)
        with Progress("predict: stiffest A1, B1, B2", total=1, enabled=progress) as bar:
            best = stiffest(pred_model, regions=("A1", "B1", "B2"), orders=(1, 2, 3), grid="paper")
            bar.advance()
        regions = {k: rp.RegionGains.from_optimum(v) for k, v in best.regions.items()}
        res.prediction = rp.Prediction(plan20.td_s, regions, best.elapsed_s)

        step("validate fig20")
        dev20 = DEMO_DEVICE.with_keys({"td": plan20.td_s})
        res.fig20 = rp.Fig20(dev20.text, plan20.impulse_velocity_m_s, plan20.note)
        total = len(fig20_settings(plan20.grid()))
        with Progress("validate: Fig. 20 stability ramps", total, enabled=progress) as bar:
            for m in fig20_ramps(dev20, pred_model, plan20):
                res.fig20.add(m)
                res.save(path)
                bar.advance(note=m.setting.describe())

        step("validate fig21")
        dev21 = DEMO_DEVICE.with_keys({"delta": plan21.delta_m, "td": 0.0})
        model21 = _with(ident, delta_m=plan21.delta_m, td_s=0.0)
        res.fig21 = rp.Fig21(dev21.text, plan21.f0, plan21.n, plan21.delta_m, 0.0)
        with Progress("validate: Fig. 21 limit cycles", plan21.count, enabled=progress) as bar:
            for c in fig21_checks(dev21, model21, plan21):
                res.fig21.add(c, keep_s=HISTORY_S)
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
        out, index, path, out / "gains.json", out / "model.json",
        time.monotonic() - t_start, res.fig20.max_abs_error,
    )  # fmt: skip
