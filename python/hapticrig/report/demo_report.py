"""The demo's HTML report: one section per demo result, each drawn from typed results.

:func:`write_report` renders whatever it is given (a full or partial
:class:`~hapticrig.report.results.DemoResults`, a model, an envelope) and skips
the sections it has nothing for.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from .._core import DeviceModel
from ..envelope import load_envelope
from ..experiments.registry import experiment
from . import figures
from .page import Figure, Report, Section, Table
from .results import DemoResults

__all__ = ["write_report"]


def _with(model: DeviceModel, **fields: float) -> DeviceModel:
    d = model.to_dict()
    d.update(fields)
    return DeviceModel.from_dict(d, source="report")


def write_report(
    out_dir: str | os.PathLike[str],
    *,
    results: DemoResults | None = None,
    model: DeviceModel | None = None,
    gains: dict[str, Any] | None = None,
    extra_sections: Sequence[Section] = (),
) -> Path:
    """Write the HTML report; returns the path of ``index.html``.

    Parameters
    ----------
    out_dir : path-like
        Directory of the page (created; figures under ``figures/``).
    results : DemoResults, optional
        A demo's results (:func:`~hapticrig.report.results.load_results`); supplies
        the model, the measurements and the time histories.
    model : DeviceModel, optional
        Identified model (default: the results' one).
    gains : dict, optional
        A loaded envelope (default: the results' ``gains.json`` beside them, if any).
    extra_sections : sequence of hapticrig.report.page.Section
        Appended after the rest (e.g. a design sweep's atlas, ``hapticrig report --sweep``).

    Raises
    ------
    ValueError
        When none of results, model or gains is given.
    """
    if results is None and model is None and gains is None and not extra_sections:
        raise ValueError(
            "report needs --results, --model, --gains or --sweep (e.g. --results "
            "hapticrig-demo/results.json)"
        )
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    work = out / "_png"
    work.mkdir(exist_ok=True)
    ident = results.identification if results else None
    if model is None and ident is not None:
        model = DeviceModel.from_dict(ident.model, source="results.json")
    if gains is None and results is not None and results.gains is not None:
        gpath = (results.directory or out.parent) / results.gains.file
        if gpath.is_file():
            gains = load_envelope(gpath)
    pred_model = None
    if model is not None:
        td = results.prediction.model_td_s if results and results.prediction else model.td
        pred_model = _with(model, td_s=float(td))
    report = Report("hapticrig: identify, predict, validate, export")
    sections: list[Callable[[], Section | None]] = [
        lambda: _run_section(results),
        lambda: _model_section(model, ident.truth if ident else None, work),
        lambda: _prediction_section(results),
        lambda: _gains_section(gains, results, work),
        lambda: _fig20_section(results, pred_model, work),
        lambda: _fig21_section(results, model, work),
        lambda: _loop_section(results),
        lambda: _impulse_section(results, work),
    ]
    for make in sections:
        section = make()
        if section is not None:
            report.add(section)
    for extra in extra_sections:  # hapticrig report --sweep
        report.add(extra)
    return report.write(out)


def _registered(name: str) -> str:
    """The registry's one-line account of experiment ``name`` and what it is compared with."""
    ex = experiment(name)
    return f"Experiment '{ex.name}': {ex.description}; predicted: {ex.prediction}."


def _run_section(res: DemoResults | None) -> Section:
    paragraphs = [
        f"Status: {res.status if res else 'no demo results'}.",
        f"Device: {res.device if res else '-'}.",
    ]
    if res is not None and res.wall_s is not None:
        paragraphs.append(f"Wall time: {res.wall_s:.1f} s (hapticrig {res.version}).")
    return Section("Run", paragraphs=paragraphs)


def _model_section(
    model: DeviceModel | None, truth: dict[str, Any] | None, work: Path
) -> Section | None:
    if model is None:
        return None
    d = model.to_dict()
    rows: list[list[object]] = []
    for key, std, unit, label in (
        ("m_kg", "m_std_kg", "kg", "m"),
        ("b_Ns_per_m", "b_std_Ns_per_m", "Ns/m", "b"),
        ("c_N", "c_std_N", "N", "c"),
    ):
        row: list[object] = [
            label,
            unit,
            float(d.get(key, math.nan)),
            float(d.get(std) or math.nan),
        ]
        row.append(float(truth[key]) if truth else "-")
        rows.append(row)
    for key, unit, label in (("delta_m", "m", "delta"), ("T_s", "s", "T")):
        rows.append([label, unit, float(d[key]), "-", float(truth[key]) if truth else "-"])
    table = Table(
        ["parameter", "unit", "identified", "std over trials", "true (Table IV)"],
        rows,
        caption="Identified model",
    )
    fig = Figure(
        figures.plot_model(d, truth, work / "model.png"),
        "identified m, b, c with ±2σ over trials; dashed: truth",
    )
    return Section("Identified model", tables=[table], figures=[fig])


def _dash(v: object) -> object:
    return "-" if v is None else v


def _prediction_section(res: DemoResults | None) -> Section | None:
    if res is None or res.prediction is None:
        return None
    p = res.prediction
    rows = [[k, v.K_max, v.B, _dash(v.f0), _dash(v.n), v.binding] for k, v in p.regions.items()]
    table = Table(
        ["region", "K_max [N/m]", "B [Ns/m]", "f0 [Hz]", "n", "binding"],
        rows,
        caption="Stiffest gains",
    )
    title = (
        f"Stiffest gains per region (identified model, td = {1e3 * p.model_td_s:g} ms, "
        "Table I grid)"
    )
    return Section(title, tables=[table])


def _gains_section(
    gains: dict[str, Any] | None, res: DemoResults | None, work: Path
) -> Section | None:
    if gains is None:
        return None
    gm = DeviceModel.from_dict(gains["device_model"], source="gains.json")
    rec = gains.get("recommended", {})
    sec = Section("Exported gains envelope")
    basis = gains.get("limit_basis")
    if isinstance(basis, dict) and basis.get("method") == "confidence":
        how = (
            f"limits that hold with probability {basis['confidence']} over the model's "
            f"uncertainty ({basis.get('uncertainty_method', '')}), margin {gains['margin']}"
        )
    else:
        how = f"margin {gains['margin']} of the nominal model's limits"
    sec.paragraphs.append(
        f"{len(gains['regions'])} regions, {how}, criterion "
        f"{gains['criterion']}, model {gains['model_hash'][:19]}."
    )
    if rec:
        row = [
            rec["region"],
            rec["K_N_per_m"],
            rec["B_Ns_per_m"],
            rec["f0_Hz"],
            rec["n"],
            rec["stiffest_K_N_per_m"],
            f"P = {rec['probability']}" if "probability" in rec else f"margin {gains['margin']}",
        ]
        sec.tables.append(
            Table(
                [
                    "region",
                    "K [N/m]",
                    "B [Ns/m]",
                    "f0 [Hz]",
                    "n",
                    "stiffest K [N/m]",
                    "stable with",
                ],
                [row],
                caption="Recommended (exported) gains",
            )
        )
    sec.figures.append(
        Figure(
            figures.plot_regions(gm, gains, work / "regions.png"),
            "K-B boundaries with the exported gains marked",
        )
    )
    g = res.gains if res else None
    if g is not None:
        sec.paragraphs.append(
            f"1.3 x the predicted stability boundary ({1.3 * g.stability_limit_at_recommended:.4g}"
            " N/m) is "
            + ("NOT refused: " if g.over_1p3.inside else "refused: ")
            + "; ".join(g.over_1p3.violations)
        )
    return sec


def _fig20_section(
    res: DemoResults | None, pred_model: DeviceModel | None, work: Path
) -> Section | None:
    if res is None or res.fig20 is None or not res.fig20.rows or pred_model is None:
        return None
    f20 = res.fig20
    rows = [
        [
            r.B,
            r.f0,
            r.n,
            r.measured_K_max,
            r.predicted_identified_friction,
            r.predicted_identified_linear,
            f"{100 * r.relative_error:+.2f} %",
        ]
        for r in f20.rows
    ]
    header = [
        "B [Ns/m]",
        "f0 [Hz]",
        "n",
        "measured K_max",
        "predicted (friction)",
        "predicted (21)",
        "error",
    ]
    return Section(
        "Uncoupled stability: predicted (identified model) vs measured (Fig. 20)",
        paragraphs=[
            _registered("stability"),
            f"Device {f20.device}, impulse v0 = {f20.impulse_velocity_m_s} m/s. {f20.note}. "
            f"Largest disagreement {100 * f20.max_abs_error:.2f} %.",
        ],
        tables=[Table(header, rows, caption="Fig. 20 agreement")],
        figures=[
            Figure(
                figures.plot_fig20(f20, work / "fig20.png"),
                "curves: identified-model predictions; circles: measured",
            )
        ],
    )


def _fig21_section(
    res: DemoResults | None, model: DeviceModel | None, work: Path
) -> Section | None:
    if res is None or res.fig21 is None or not res.fig21.malicious or model is None:
        return None
    f21 = res.fig21
    m21 = _with(model, delta_m=f21.delta_m, td_s=f21.td_s)
    rows = [
        [r.B, r.measured_onset_K, r.predicted_identified_K, f"{100 * r.relative_error:+.2f} %"]
        for r in f21.malicious
    ]
    sec = Section(
        "Quantization limit cycles: predicted vs measured (Fig. 21)",
        paragraphs=[
            _registered("malicious-touch"),
            _registered("uncoupled-limit-cycle"),
            f"Device {f21.device}, f0 = {f21.f0} Hz, n = {f21.n}.",
        ],
        tables=[
            Table(
                ["B [Ns/m]", "measured onset K", "predicted (52)", "error"],
                rows,
                caption="Fig. 21 malicious-touch onsets",
            )
        ],
        figures=[
            Figure(
                figures.plot_fig21(m21, f21, work / "fig21.png"),
                "onsets (52), (53) from the identified model; circles: measured",
            )
        ],
    )
    if f21.uncoupled:
        sec.tables.append(
            Table(
                ["K [N/m]", "B [Ns/m]", "limit cycle", "amplitude [counts]", "(53) onset K"],
                [
                    [
                        u.K,
                        u.B,
                        u.limit_cycle,
                        _dash(u.amplitude_counts),
                        u.predicted_onset_identified_K,
                    ]
                    for u in f21.uncoupled
                ],
                caption="Uncoupled limit-cycle trials",
            )
        )
        sec.figures.append(
            Figure(
                figures.plot_histories(
                    f21.uncoupled, work / "histories.png", "uncoupled, last 0.1 s of actuator force"
                ),
                "uncoupled limit-cycle trials: time histories",
            )
        )
    if f21.malicious_histories:
        sec.tables.append(
            Table(
                ["K [N/m]", "B [Ns/m]", "limit cycle", "(52) onset K"],
                [
                    [u.K, u.B, u.limit_cycle, u.predicted_onset_identified_K]
                    for u in f21.malicious_histories
                ],
                caption="Primed malicious-touch trials",
            )
        )
        sec.figures.append(
            Figure(
                figures.plot_histories(
                    f21.malicious_histories,
                    work / "malicious.png",
                    "primed malicious touch, last 0.1 s of actuator force",
                ),
                "malicious-touch limit-cycle time histories (Fig. 21(b))",
            )
        )
    return sec


def _loop_section(res: DemoResults | None) -> Section | None:
    if res is None or res.loop_run is None:
        return None
    lr = res.loop_run
    return Section(
        "Exported gains on the real-time loop",
        paragraphs=[lr.message] if lr.message else [],
        tables=[
            Table(
                ["device", "reason", "ticks", "brake ticks", "log"],
                [[lr.device, lr.reason, lr.ticks, _dash(lr.brake_ticks), lr.log]],
                caption=f"Loop run ({lr.duration_s:g} s, lockstep clock, safety interlocks on)",
            )
        ],
    )


def _impulse_section(res: DemoResults | None, work: Path) -> Section | None:
    if res is None or res.impulse_run is None:
        return None
    ir = res.impulse_run
    return Section(
        "Exported gains under repeated impulses",
        paragraphs=[
            _registered("impulse-run"),
            f"unstable: {ir.unstable}, limit cycle: {ir.limit_cycle}; decay ratios per impulse: "
            + ", ".join(f"{x:.3g}" for x in ir.decay_ratios),
        ],
        figures=[
            Figure(
                figures.plot_impulse_run(ir, work / "impulses.png"),
                "position and force under the impulses",
            )
        ],
    )
