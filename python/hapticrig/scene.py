"""Scene files (TOML): what is rendered, who touches it, what is run and predicted.

A scene names the device (a URI such as ``sim://phantom?td=0.005`` or a model
file), the virtual environment (spring-damper with velocity filter, a
unilateral wall, or a general LTI law), the interaction (nobody, a human
impedance, the malicious touch), the experiments to run and the predictions
wanted. It decides which model elements are simulated and which analyses are
computed: nothing the scene does not need is modelled, and
:meth:`Scene.model_elements` says what was left out and why.

Example::

    [scene]
    name = "fig20"
    description = "Uncoupled stability boundary of the Phantom, td = 5 ms"

    [device]
    uri = "sim://phantom?td=0.005"

    [environment]
    type = "spring-damper"
    K = 100.0        # N/m
    B = 0.5          # Ns/m
    f0 = 30.0        # Hz, velocity filter cut-off
    n = 1            # filter order

    [interaction]
    type = "uncoupled"

    [[experiment]]
    type = "stability"
    B = [0.0, 0.5, 1.0]
    f0 = [20.0, 30.0, 50.0, 100.0]
    n = [1, 2, 3]

    [predictions]
    want = ["uncoupled-stability"]
"""

from __future__ import annotations

import itertools
import math
import os
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ._core import MAX_FILTER_ORDER
from .device import DeviceSpec
from .experiments import EXPERIMENTS, LAW_KINDS, LawSpec
from .plant_relevance import DEFAULT_TOLERANCE, Relevance, assess_elements, dropped_keys

__all__ = [
    "ENVIRONMENT_TYPES",
    "EXPERIMENT_TYPES",
    "INTERACTION_TYPES",
    "NYQUIST_PREDICTIONS",
    "PREDICTIONS",
    "Environment",
    "ExperimentSpec",
    "Interaction",
    "ModelElement",
    "Scene",
    "SceneError",
    "load_scene",
    "parse_scene",
]

ENVIRONMENT_TYPES = LAW_KINDS
INTERACTION_TYPES = ("uncoupled", "human", "malicious")
#: The registered experiments (:data:`hapticrig.experiments.EXPERIMENTS`).
EXPERIMENT_TYPES = tuple(EXPERIMENTS)
#: Predictions evaluated at the Nyquist frequency: the band of "model only what
#: the scene requires" (:mod:`hapticrig.plant_relevance`) extends to 1/(2T) for them.
NYQUIST_PREDICTIONS = ("passivity", "quantization", "limit-cycles")
PREDICTIONS = (
    "passivity",
    "uncoupled-stability",
    "coupled-stability",
    "quantization",
    "limit-cycles",
    "accuracy",
)


class SceneError(ValueError):
    """A scene file is malformed; the message names the file, the field and the fix."""


#: The virtual environment rendered by the loop is a law spec of the experiments:
#: ``kind`` ("spring-damper", "wall" or "lti"), K [N/m], B [Ns/m], f0 [Hz] or None,
#: n, wall_position [m] and, for "lti", num/den of Q(z) in powers of z^-1.
Environment = LawSpec


@dataclass(frozen=True)
class Interaction:
    """Who touches the device.

    Attributes
    ----------
    kind : str
        ``"uncoupled"`` (nobody), ``"human"`` (impedance m_h s + b_h + k_h/s
        about a hand position, Eq. 1) or ``"malicious"`` (the Section V-C2
        user pressing lightly near a quantization boundary).
    m_h, b_h, k_h : float
        Human mass [kg], damping [Ns/m] and stiffness [N/m].
    press_force : float
        Constant force the user presses with [N] (human and malicious).
    primed : bool
        Malicious only: start on the back-and-forth orbit (worst case).
    """

    kind: str = "uncoupled"
    m_h: float = 0.0
    b_h: float = 0.0
    k_h: float = 0.0
    press_force: float = 0.0
    primed: bool = False

    @property
    def has_human(self) -> bool:
        return self.kind != "uncoupled"


@dataclass(frozen=True)
class ExperimentSpec:
    """One experiment of the scene: its type and its parameters as given."""

    kind: str
    params: Mapping[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class ModelElement:
    """One element of the Fig. 2(a) model or one analysis, and whether it is used."""

    name: str
    included: bool
    reason: str


@dataclass(frozen=True)
class Scene:
    """A parsed, validated scene file."""

    name: str
    description: str
    device: str
    environment: Environment
    interaction: Interaction
    experiments: tuple[ExperimentSpec, ...]
    predictions: tuple[str, ...]
    source: str

    def plant_relevance(self, model: Any, *, tolerance: float = DEFAULT_TOLERANCE) -> Relevance:
        """Which of the model's plant elements (mode, amplifier lag, stiction,
        jitter) matter in this scene's band (the rule of :mod:`hapticrig.plant_relevance`).

        Parameters
        ----------
        model : DeviceModel
            The device model with its elements.
        tolerance : float
            Relative effect below which an element is dropped [-] (default 1 %).
        """
        to_nyquist = any(p in NYQUIST_PREDICTIONS for p in self.predictions)
        return assess_elements(
            model,
            self.laws(),
            to_nyquist=to_nyquist,
            coupled=self.interaction.has_human,
            tolerance=tolerance,
        )

    def laws(self) -> list[Environment]:
        """The environment's law and each experiment's (B, f0, n) variants of it.

        A spring-damper or wall environment takes each experiment's B, f0 and
        n lists (the environment's values where one is not given); an LTI
        environment is one law.
        """
        env = self.environment
        out = [env]
        if not env.has_gains:
            return out
        for spec in self.experiments:
            p = spec.params

            def values(key: str, default: Any, p: Mapping[str, Any] = p) -> list[Any]:
                v = p.get(key, default)
                return list(v) if isinstance(v, list) else [v]

            for B, f0, n in itertools.product(
                values("B", env.B), values("f0", env.f0), values("n", env.n)
            ):
                law = env.with_gains(env.K, float(B), None if f0 is None else float(f0), int(n))
                if law not in out:
                    out.append(law)
        return out

    def reduce_device(
        self, device: str | DeviceSpec | None = None, *, tolerance: float = DEFAULT_TOLERANCE
    ) -> tuple[DeviceSpec, Relevance]:
        """The simulated device without the elements this scene does not need.

        The dropped elements are switched off by sim:// query keys (e.g.
        ``mode_f_hz=0``), so the simulator does not integrate them and the
        predictions use the same reduced model; a device without elements is
        returned unchanged.

        Parameters
        ----------
        device : str or DeviceSpec, optional
            Default the scene's ``[device]``; must be simulated.
        tolerance : float
            See :meth:`plant_relevance`.

        Raises
        ------
        ValueError
            For a real device (its elements are physical, not switched off).
        """
        spec = DeviceSpec.parse(device or self.device)
        if not spec.simulated:
            raise ValueError(
                f"{self.source}: only a simulated device's elements can be dropped; "
                f"{spec.uri!r} is a real device (use its model file's elements as identified)"
            )
        model = spec.model()
        relevance = self.plant_relevance(model, tolerance=tolerance)
        keys = dropped_keys(model, relevance)
        return spec.with_keys(keys, what="dropped plant elements"), relevance

    def model_elements(
        self,
        *,
        c: float,
        delta: float,
        td: float,
        b: float | None = None,
        relevance: Relevance | None = None,
    ) -> list[ModelElement]:
        """Which model elements and analyses this scene needs, and why.

        Parameters
        ----------
        c : float
            Coulomb friction of the device [N].
        delta : float
            Encoder quantization [m].
        td : float
            Delay [s].
        b : float, optional
            Viscous damping [Ns/m].
        relevance : Relevance, optional
            The decisions on the device's plant elements (:meth:`reduce_device`);
            each becomes an entry, dropped ones with the figure that dropped them.
        """
        env, hum = self.environment, self.interaction
        out = [
            ModelElement("mass", True, "always: the device's inertia"),
            _element("viscous damping", b is None or b > 0.0, "b = 0", "b > 0"),
            _element("Coulomb friction", c > 0.0, "c = 0", f"c = {c:g} N"),
            _element("encoder quantizer", delta > 0.0, "delta = 0", f"delta = {delta:g} m"),
            _element("delay stage", td > 0.0, "td = 0", f"td = {td:g} s"),
            _element(
                "velocity estimate D(z)",
                env.has_velocity_estimate,
                "B = 0" if env.kind != "lti" else "general LTI law has its own dynamics",
                f"B = {env.B:g} Ns/m",
            ),
            _element(
                "velocity filter H(z)^n",
                env.has_velocity_filter,
                _no_filter_reason(env),
                f"n = {env.n}, f0 = {env.f0} Hz",
            ),
            _element(
                "human impedance",
                hum.has_human,
                "uncoupled: nobody touches the device",
                f"{hum.kind}: m_h = {hum.m_h:g}, b_h = {hum.b_h:g}, k_h = {hum.k_h:g}",
            ),
        ]
        if relevance is not None:
            out += [ModelElement(d.name, d.kept, d.reason) for d in relevance.decisions]
        for name in PREDICTIONS:
            out.append(
                _element(
                    f"analysis: {name}",
                    name in self.predictions,
                    "not asked for in [predictions]",
                    "asked for in [predictions]",
                )
            )
        return out


def _element(name: str, included: bool, why_not: str, why: str) -> ModelElement:
    return ModelElement(name, included, why if included else why_not)


def _no_filter_reason(env: Environment) -> str:
    if env.kind == "lti":
        return "general LTI law has its own dynamics"
    if env.B == 0.0:
        return "no filter: B = 0"
    if env.n == 0 or env.f0 is None:
        return "no filter: n = 0"
    return ""


def load_scene(path: str | os.PathLike[str]) -> Scene:
    """Read and validate a scene TOML file.

    Raises
    ------
    FileNotFoundError
        If the file does not exist.
    SceneError
        If it is not valid TOML or a field is wrong; the message names the
        file, the field and what to write instead.
    """
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"scene file '{p}' does not exist")
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise SceneError(f"{p}: not valid TOML ({exc})") from exc
    return parse_scene(data, source=str(p), base_dir=p.parent)


def parse_scene(
    data: Mapping[str, Any], *, source: str = "<scene>", base_dir: Path | None = None
) -> Scene:
    """Validate a scene given as a mapping (the parsed TOML)."""
    r = _Reader(source)
    r.only(data, "", ("scene", "device", "environment", "interaction", "experiment", "predictions"))
    meta = r.table(data, "scene", required=False)
    r.only(meta, "scene", ("name", "description"))
    name = r.string(meta, "scene", "name", default=Path(source).stem)
    description = r.string(meta, "scene", "description", default="")

    dev = r.table(data, "device", required=True)
    r.only(dev, "device", ("uri", "model"))
    if ("uri" in dev) == ("model" in dev):
        raise SceneError(
            f"{source}: [device] needs exactly one of 'uri' (e.g. \"sim://phantom\") "
            "or 'model' (a model file or shipped name)"
        )
    if "uri" in dev:
        device = r.string(dev, "device", "uri")
    else:
        model = r.string(dev, "device", "model")
        mp = Path(model)
        if base_dir is not None and mp.suffix == ".json" and not mp.is_absolute():
            model = str((base_dir / mp).resolve())
        device = f"sim://{model}"

    environment = _environment(r, r.table(data, "environment", required=True))
    interaction = _interaction(r, r.table(data, "interaction", required=False))

    experiments = []
    raw = data.get("experiment", [])
    if isinstance(raw, Mapping):
        raw = [raw]
    if not isinstance(raw, list):
        raise SceneError(f"{source}: 'experiment' must be an array of tables ([[experiment]])")
    for i, item in enumerate(raw):
        where = f"experiment[{i}]"
        if not isinstance(item, Mapping):
            raise SceneError(f"{source}: {where} must be a table")
        kind = r.choice(item, where, "type", EXPERIMENT_TYPES)
        params = {k: v for k, v in item.items() if k != "type"}
        fields = EXPERIMENTS[kind].option_names
        allowed = ("type", "B", "f0", "n", "K", *fields) + (
            ("duration",) if "duration_s" in fields else ()
        )
        r.only(item, where, allowed)
        for key in ("B", "f0", "n", "K"):
            if key in params:
                values = params[key] if isinstance(params[key], list) else [params[key]]
                for v in values:
                    r.check_number(v, where, key, integer=(key == "n"))
        experiments.append(ExperimentSpec(kind, params))

    pred = r.table(data, "predictions", required=False)
    r.only(pred, "predictions", ("want",))
    want = pred.get("want", [])
    if not isinstance(want, list) or not all(isinstance(w, str) for w in want):
        raise SceneError(f"{source}: [predictions].want must be a list of strings")
    for w in want:
        if w not in PREDICTIONS:
            raise SceneError(
                f"{source}: [predictions].want has unknown prediction '{w}'; "
                f"choose from {', '.join(PREDICTIONS)}"
            )
    return Scene(
        name=name,
        description=description,
        device=device,
        environment=environment,
        interaction=interaction,
        experiments=tuple(experiments),
        predictions=tuple(want),
        source=source,
    )


def _environment(r: _Reader, env: Mapping[str, Any]) -> Environment:
    kind = r.choice(env, "environment", "type", ENVIRONMENT_TYPES)
    if kind == "lti":
        r.only(env, "environment", ("type", "num", "den"))
        num = r.numbers(env, "environment", "num")
        den = r.numbers(env, "environment", "den")
        if not den or den[0] == 0.0:
            raise SceneError(
                f"{r.source}: [environment].den must start with a non-zero coefficient "
                f"(causal law in powers of z^-1), got {list(den)}"
            )
        return Environment(kind, num=num, den=den)
    allowed = ("type", "K", "B", "f0", "n") + (("wall_position",) if kind == "wall" else ())
    r.only(env, "environment", allowed)
    K = r.number(env, "environment", "K", unit="N/m")
    B = r.number(env, "environment", "B", unit="Ns/m", default=0.0)
    n = int(r.number(env, "environment", "n", unit="", default=0.0, integer=True))
    if not 0 <= n <= MAX_FILTER_ORDER:
        raise SceneError(
            f"{r.source}: [environment].n must be >= 0 (0: no filter) and at most "
            f"{MAX_FILTER_ORDER} (the loop's filter cascade), got {n}"
        )
    f0: float | None = None
    if "f0" in env:
        f0 = r.number(env, "environment", "f0", unit="Hz")
        if f0 <= 0.0:
            raise SceneError(
                f"{r.source}: [environment].f0 must be a positive cut-off in Hz, got {f0}; "
                "omit it (and set n = 0) for no filter"
            )
    elif n > 0:
        raise SceneError(
            f"{r.source}: [environment] has filter order n = {n} but no cut-off f0 [Hz]"
        )
    wall = r.number(env, "environment", "wall_position", unit="m", default=0.0)
    return Environment(kind, K=K, B=B, f0=f0, n=n, wall_position=wall)


def _interaction(r: _Reader, hum: Mapping[str, Any]) -> Interaction:
    if not hum:
        return Interaction()
    kind = r.choice(hum, "interaction", "type", INTERACTION_TYPES)
    if kind == "uncoupled":
        r.only(hum, "interaction", ("type",))
        return Interaction()
    r.only(hum, "interaction", ("type", "m_h", "b_h", "k_h", "press_force", "primed"))
    vals = {}
    for key, unit in (("m_h", "kg"), ("b_h", "Ns/m"), ("k_h", "N/m")):
        vals[key] = r.number(hum, "interaction", key, unit=unit, default=0.0)
        if vals[key] < 0.0:
            raise SceneError(
                f"{r.source}: [interaction].{key} must be >= 0 {unit} (a passive hand), "
                f"got {vals[key]}"
            )
    press = r.number(hum, "interaction", "press_force", unit="N", default=0.0)
    primed = hum.get("primed", False)
    if not isinstance(primed, bool):
        raise SceneError(f"{r.source}: [interaction].primed must be true or false")
    if primed and kind != "malicious":
        raise SceneError(f"{r.source}: [interaction].primed only applies to type = 'malicious'")
    return Interaction(kind, press_force=press, primed=primed, **vals)


class _Reader:
    """Typed field access whose errors name the file, the field and the fix."""

    def __init__(self, source: str) -> None:
        self.source = source

    def only(self, table: Mapping[str, Any], where: str, allowed: Sequence[str]) -> None:
        for key in table:
            if key not in allowed:
                place = f"[{where}]" if where else "top level"
                raise SceneError(
                    f"{self.source}: unknown field '{key}' in {place}; "
                    f"allowed: {', '.join(allowed)}"
                )

    def table(self, data: Mapping[str, Any], key: str, *, required: bool) -> Mapping[str, Any]:
        if key not in data:
            if required:
                raise SceneError(f"{self.source}: missing table [{key}]")
            return {}
        value = data[key]
        if not isinstance(value, Mapping):
            raise SceneError(f"{self.source}: '{key}' must be a table ([{key}])")
        return value

    def string(
        self, table: Mapping[str, Any], where: str, key: str, default: str | None = None
    ) -> str:
        if key not in table:
            if default is None:
                raise SceneError(f"{self.source}: missing field [{where}].{key}")
            return default
        value = table[key]
        if not isinstance(value, str) or (not value and default is None):
            raise SceneError(f"{self.source}: [{where}].{key} must be a non-empty string")
        if "\x00" in value:
            raise SceneError(
                f"{self.source}: [{where}].{key} contains a NUL character (\\u0000); "
                "write the name or path without it"
            )
        return value

    def choice(self, table: Mapping[str, Any], where: str, key: str, choices: Sequence[str]) -> str:
        value = table.get(key)
        if value not in choices:
            raise SceneError(
                f"{self.source}: [{where}].{key} = {value!r} is not one of {', '.join(choices)}"
            )
        return str(value)

    def check_number(self, value: Any, where: str, key: str, *, integer: bool = False) -> float:
        ok = isinstance(value, int | float) and not isinstance(value, bool)
        if not ok or not math.isfinite(float(value)):
            raise SceneError(
                f"{self.source}: [{where}].{key} must be a finite number, got {value!r}"
            )
        if integer and isinstance(value, float) and not value.is_integer():
            raise SceneError(
                f"{self.source}: [{where}].{key} must be a whole number, got {value!r}"
            )
        return float(value)

    def number(
        self,
        table: Mapping[str, Any],
        where: str,
        key: str,
        *,
        unit: str,
        default: float | None = None,
        integer: bool = False,
    ) -> float:
        if key not in table:
            if default is None:
                raise SceneError(f"{self.source}: missing field [{where}].{key} [{unit}]")
            return default
        return self.check_number(table[key], where, key, integer=integer)

    def numbers(self, table: Mapping[str, Any], where: str, key: str) -> tuple[float, ...]:
        value = table.get(key)
        if not isinstance(value, list) or not value:
            raise SceneError(f"{self.source}: [{where}].{key} must be a non-empty list of numbers")
        return tuple(self.check_number(v, where, key) for v in value)
