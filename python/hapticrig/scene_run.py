"""Running a scene: which model elements are simulated, which analyses are computed.

A scene (:mod:`hapticrig.scene`) lists experiments as ``[[experiment]]`` tables
whose ``B``, ``f0``, ``n`` (and ``K``) may be lists; missing ones come from the
scene's ``[environment]``. :func:`plan_scene` expands them into concrete
configurations and applies the scene's rule "model only what is required":

* with ``B = 0`` the law has no velocity estimate and no filter, so the
  configuration is run with ``n = 0`` (no H(z)^n, no D(z)); all (f0, n) with
  B = 0 are one configuration, measured once ("no filter: B = 0");
* the device's own elements (friction, quantizer, delay) are reported as
  included or left out from the device model (``c = 0``, ``delta = 0``, ``td = 0``);
* analyses not asked for in ``[predictions]`` are not computed.

:func:`run_scene` then runs every planned configuration on the scene's device
(or an override URI) through the experiment registry
(:data:`hapticrig.experiments.EXPERIMENTS`: each experiment's options, run,
prediction and row are defined there once) and prints one line per result
beside the prediction. The environment of any type (spring-damper, wall, LTI)
is the law the experiments render, on any device; experiments that vary the
gains need one that has them.
"""

from __future__ import annotations

import itertools
import math
import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, TextIO

import numpy as np

from .analysis.accuracy import effective_impedance
from .analysis.passivity import sampled_data_passive
from .analysis.plant import HumanImpedance
from .analysis.quantization import (
    l1_norm,
    malicious_k_max,
    no_malicious_limit_cycles,
    no_uncoupled_limit_cycles,
    predict_limit_cycle,
    quantization_error_passive,
    uncoupled_lc_k_max,
)
from .analysis.stability import law_stability, uncoupled_k_max
from .device import DeviceSpec
from .experiments import Setting, experiment
from .jsonsafe import json_safe
from .progress import Progress
from .scene import ModelElement, Scene

__all__ = [
    "PlannedConfig",
    "ScenePlan",
    "SceneRunResult",
    "plan_scene",
    "predict_scene",
    "run_scene",
]


@dataclass(frozen=True)
class PlannedConfig:
    """One concrete experiment configuration.

    Attributes
    ----------
    kind : str
        Experiment type (``stability``, ``uncoupled-limit-cycle``, ``malicious-touch``, ``run``).
    B : float
        Virtual damping [Ns/m].
    f0 : float or None
        Filter cut-off [Hz] (None when no filter is simulated).
    n : int
        Filter order actually simulated (0 when B = 0).
    K : float or None
        Stiffness [N/m] for fixed-K trials; None for boundary searches.
    stands_for : tuple of (float or None, int)
        The (f0, n) pairs of the scene this configuration represents.
    params : dict
        The experiment table's other settings: fields of the experiment's
        options (``duration`` is the run's ``duration_s``).
    """

    kind: str
    B: float
    f0: float | None
    n: int
    K: float | None = None
    stands_for: tuple[tuple[float | None, int], ...] = ()
    params: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class ScenePlan:
    """What a scene runs, on which device, and what it leaves out."""

    device: str
    configs: tuple[PlannedConfig, ...]
    elements: tuple[ModelElement, ...]
    notes: tuple[str, ...]

    @property
    def left_out(self) -> list[ModelElement]:
        """The model elements and analyses the scene does not need."""
        return [e for e in self.elements if not e.included]

    def describe(self) -> str:
        """Lines 'left out: ... (why)' and the notes on collapsed configurations."""
        lines = [f"left out: {e.name} ({e.reason})" for e in self.left_out]
        lines += [f"note: {n}" for n in self.notes]
        return "\n".join(lines)


def _values(params: dict[str, Any], key: str, default: Any) -> list[Any]:
    value = params.get(key, default)
    return list(value) if isinstance(value, list) else [value]


def plan_scene(scene: Scene, device: str | DeviceSpec | None = None) -> ScenePlan:
    """Expand a scene's experiments into configurations and list what is left out.

    Parameters
    ----------
    scene : Scene
        A loaded scene.
    device : str or DeviceSpec, optional
        Device overriding the scene's ``[device]``.

    Raises
    ------
    ValueError
        An experiment that varies the gains on an LTI environment, or a
        filter order without a cut-off.
    """
    dev = DeviceSpec.parse(device or scene.device)
    env = scene.environment
    for e in scene.experiments:
        if experiment(e.kind).needs_gains and not env.has_gains:
            raise ValueError(
                f"{scene.source}: the {e.kind} experiment varies the law's gains K, B, f0, n; "
                f"[environment] type = '{env.kind}' has none (its Q(z) is num/den): use "
                "type = 'spring-damper' or 'wall', or a 'run' experiment"
            )
    configs: list[PlannedConfig] = []
    notes: list[str] = []
    for spec in scene.experiments:
        p = dict(spec.params)
        if spec.kind == "run":
            configs.append(
                PlannedConfig("run", env.B, env.f0, env.n if env.B else 0, env.K, params=p)
            )
            continue
        Bs = [float(b) for b in _values(p, "B", env.B)]
        f0s = [None if f is None else float(f) for f in _values(p, "f0", env.f0)]
        ns = [int(n) for n in _values(p, "n", env.n)]
        Ks = [float(k) for k in _values(p, "K", None)] if "K" in p else [None]
        extra = {k: v for k, v in p.items() if k not in ("B", "f0", "n", "K")}
        for B in Bs:
            for K in Ks:
                if B == 0.0:
                    pairs = tuple(itertools.product(f0s, ns))
                    configs.append(PlannedConfig(spec.kind, 0.0, None, 0, K, pairs, extra))
                    if len(pairs) > 1:
                        notes.append(
                            f"{spec.kind}: B = 0 has no velocity estimate or filter, so its "
                            f"{len(pairs)} (f0, n) settings are one configuration, run once"
                        )
                    continue
                for f0, n in itertools.product(f0s, ns):
                    if n > 0 and f0 is None:
                        raise ValueError(
                            f"{scene.source}: {spec.kind} has n = {n} but no f0; give f0 [Hz] "
                            "in the experiment or [environment]"
                        )
                    configs.append(PlannedConfig(spec.kind, B, f0, n, K, ((f0, n),), extra))
    if dev.simulated:
        dev, relevance = scene.reduce_device(dev)  # model only what the scene requires
        model = dev.model()
        elements = scene.model_elements(
            c=float(model.c),
            delta=float(model.delta),
            td=float(model.td),
            b=float(model.b),
            relevance=relevance,
        )
    else:
        device_parts = ("viscous damping", "Coulomb friction", "encoder quantizer", "delay stage")
        elements = [
            ModelElement(e.name, True, "a real device has it") if e.name in device_parts else e
            for e in scene.model_elements(c=1.0, delta=1.0, td=1.0)
        ]
    return ScenePlan(dev.text, tuple(configs), tuple(elements), tuple(dict.fromkeys(notes)))


@dataclass
class SceneRunResult:
    """Results of :func:`run_scene`: one dict per configuration, in plan order."""

    plan: ScenePlan
    rows: list[dict[str, Any]]
    predictions: dict[str, dict[str, Any]] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return {
            "device": self.plan.device,
            "left_out": [{"name": e.name, "reason": e.reason} for e in self.plan.left_out],
            "notes": list(self.plan.notes),
            "predictions": self.predictions,
            "results": self.rows,
        }


def predict_scene(scene: Scene, model: Any) -> dict[str, dict[str, Any]]:
    """The predictions the scene's ``[predictions]`` asks for, and only those.

    Each is computed for the scene's ``[environment]`` (its K, B, f0, n, or its
    general LTI law) on ``model``:

    * ``passivity``: sampled-data passivity (13) and the damping it needs;
    * ``uncoupled-stability``: closed-loop poles of the uncoupled loop (21),
      gain margin, and for a spring-damper the boundary K_max;
    * ``coupled-stability``: the same loop closed through the scene's human
      impedance (Fig. 10); needs an interaction with a human;
    * ``quantization``: (44/45) with ||Q||_l1, (52) and (53);
    * ``limit-cycles``: the describing-function prediction (25)-(27) and the
      onsets of (52) and (53);
    * ``accuracy``: effective stiffness and damping (Sec. III-C) at 1 and 10 Hz
      and the bandwidths.

    Parameters
    ----------
    scene : Scene
    model : DeviceModel
        The device model (m [kg], b [Ns/m], c [N], delta [m], T [s], td [s]).
    """
    env = scene.environment
    spring_damper = env.has_gains
    f0 = env.f0 if env.has_velocity_filter else None
    n = env.n if env.has_velocity_filter else 0
    q = env.q(model)
    out: dict[str, dict[str, Any]] = {}
    for name in scene.predictions:
        if name == "passivity":
            p = sampled_data_passive(model, q)
            out[name] = {
                "sampled_data_passive": p.passive,
                "required_damping_Ns_per_m": p.required_damping,
            }
        elif name == "uncoupled-stability":
            st = law_stability(model, q)
            d: dict[str, Any] = {"stable": st.stable, "gain_margin": st.gain_margin}
            if spring_damper:
                d["K_max_N_per_m"] = uncoupled_k_max(model, env.B, f0, n)
            out[name] = d
        elif name == "coupled-stability":
            if not scene.interaction.has_human:
                raise ValueError(
                    f"{scene.source}: prediction 'coupled-stability' needs a human in "
                    "[interaction] (type = 'human' or 'malicious' with m_h, b_h, k_h)"
                )
            hum = scene.interaction
            st = law_stability(model, q, HumanImpedance(hum.m_h, hum.b_h, hum.k_h))
            out[name] = {"stable": st.stable, "gain_margin": st.gain_margin}
        elif name == "quantization":
            out[name] = {
                "quantization_error_passive": quantization_error_passive(model, q),
                "l1_norm": l1_norm(q).upper,
                "no_malicious_limit_cycles": no_malicious_limit_cycles(model, q),
                "no_uncoupled_limit_cycles": no_uncoupled_limit_cycles(model, q),
            }
        elif name == "limit-cycles":
            d = {"no_malicious_limit_cycles": no_malicious_limit_cycles(model, q)}
            if spring_damper:
                lc = predict_limit_cycle(model, env.K, env.B, f0, n)
                d.update(
                    describing_function_cycle=lc.exists,
                    frequency_hz=lc.w_star / (2 * math.pi),
                    amplitude_intervals=lc.amplitude_intervals,
                    malicious_onset_K=malicious_k_max(model, env.B, f0, n),
                    uncoupled_onset_K=uncoupled_lc_k_max(model, env.B, f0, n),
                )
            out[name] = d
        elif name == "accuracy":
            if not spring_damper:
                raise ValueError(
                    f"{scene.source}: prediction 'accuracy' (effective K and B) needs a "
                    "spring-damper or wall environment"
                )
            w = 2 * math.pi * np.array([1.0, 10.0])
            acc = effective_impedance(model, env.K, env.B, f0, n, w)
            out[name] = {
                "K_eff_1Hz": float(acc.K_eff[0]),
                "K_eff_10Hz": float(acc.K_eff[1]),
                "B_eff_1Hz": float(acc.B_eff[0]),
                "stiffness_bandwidth_rad_s": acc.stiffness_bandwidth,
                "damping_bandwidth_rad_s": acc.damping_bandwidth,
            }
    return json_safe(out)


def run_scene(
    scene: Scene,
    device: str | DeviceSpec | None = None,
    *,
    rel_tol: float | None = None,
    stream: TextIO | None = None,
    progress: bool = True,
    on_result: Callable[[dict[str, Any]], None] | None = None,
) -> SceneRunResult:
    """Run every experiment of ``scene`` and print measured beside predicted.

    Parameters
    ----------
    scene : Scene
    device : str or DeviceSpec, optional
        Device overriding the scene's.
    rel_tol : float, optional
        Relative bisection tolerance of the boundary searches (default: each
        experiment's own).
    stream : file, optional
        Where the table goes (default stdout).
    progress : bool
        Draw a progress bar on stderr.
    on_result : callable, optional
        Called with each result row as it completes (incremental saving).
    """
    out = stream or sys.stdout
    plan = plan_scene(scene, device)
    text = plan.describe()
    if text:
        print(text, file=out)
    spec = DeviceSpec.parse(plan.device)
    model = spec.model()
    print(
        f"scene {scene.name} on {plan.device}: measured beside predicted (stability: "
        "friction-corrected (21) at the impulse's amplitude; malicious-touch: (52); "
        "uncoupled-limit-cycle: (53))",
        file=out,
    )
    predictions = predict_scene(scene, model)
    for name, values in predictions.items():
        shown = ", ".join(f"{k} = {_fmt_value(v)}" for k, v in values.items())
        print(f"predicted {name}: {shown}", file=out)
    rows: list[dict[str, Any]] = []
    with Progress(f"validate {scene.name}", total=len(plan.configs), enabled=progress) as bar:
        for cfg in plan.configs:
            row = json_safe(_run_config(spec, cfg, rel_tol, scene))
            rows.append(row)
            print(_line(row), file=out)
            if on_result is not None:
                on_result(row)
            bar.advance(note=f"{cfg.kind} B={cfg.B:g} f0={cfg.f0} n={cfg.n}")
    return SceneRunResult(plan, rows, predictions)


def _fmt_value(v: Any) -> str:
    return f"{v:.4g}" if isinstance(v, float) else str(v)


def _run_config(
    spec: DeviceSpec, cfg: PlannedConfig, rel_tol: float | None, scene: Scene
) -> dict[str, Any]:
    exp = experiment(cfg.kind)
    params = dict(cfg.params)
    if "duration" in params:  # the scene file's name for a run's length [s]
        params["duration_s"] = params.pop("duration")
    if rel_tol is not None and "rel_tol" in exp.option_names:
        params.setdefault("rel_tol", rel_tol)
    try:
        options = exp.options(**params)
    except ValueError as exc:
        raise ValueError(f"{scene.source}: [[experiment]] type = '{cfg.kind}': {exc}") from None
    env = scene.environment
    law = env if not env.has_gains else env.with_gains(cfg.K or env.K, cfg.B, cfg.f0, cfg.n)
    result = exp.run(spec, Setting(cfg.B, cfg.f0, cfg.n, cfg.K, law), options, None, False)
    return {
        "experiment": cfg.kind,
        "B": cfg.B,
        "f0": cfg.f0,
        "n": cfg.n,
        **exp.row(result),
        "stands_for": [list(p) for p in cfg.stands_for],
        "K": cfg.K,
    }


def _line(row: dict[str, Any]) -> str:
    def f(x: Any) -> str:
        return f"{x:10.3f}" if isinstance(x, int | float) and math.isfinite(x) else f"{'-':>10s}"

    f0 = "-" if row["f0"] is None else f"{row['f0']:g}"
    meas, pred = row.get("measured"), row.get("predicted")
    ratio = meas / pred if isinstance(meas, float) and isinstance(pred, float) and pred else None
    extra = f" {row['reason']}" if "reason" in row else ""
    return (
        f"{row['experiment']:>22s} B={row['B']:<5g} f0={f0:<5s} n={row['n']} "
        f"measured {f(meas)} predicted {f(pred)} ratio {f(ratio)}{extra}"
    )
