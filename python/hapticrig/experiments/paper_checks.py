"""The paper's validation figures as sequences of registry experiments.

Each function runs one figure's experiments on a device, one setting at a time,
and yields each measurement with the predictions it is compared against, so a
caller (the demo) can record and report every item as it arrives:

The settings of each figure are a plan (:class:`Fig20Plan`, :class:`Fig21Plan`):
the paper's by default, a documented subset with ``quick()``.

* :func:`fig20_ramps` -- the Fig. 20 stability ramps over a (B, f0, n) grid;
  B = 0 has no velocity estimate and so no filter: it is measured once and
  stands for every (f0, n) of the grid.
* :func:`fig21_checks` -- the Fig. 21 checks at one (f0, n): the malicious-touch
  onset for each B, then uncoupled limit-cycle and malicious-touch trials at
  fixed K with their force records kept.
* :func:`run_in_envelope` -- a law at gains from a gains envelope on the
  real-time loop, refused before the first tick unless the envelope allows the
  gains on the device it opened (as ``hapticrig run --gains`` does).
"""

from __future__ import annotations

import os
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

from ..analysis.quantization import uncoupled_lc_k_max
from ..analysis.stability import uncoupled_k_max
from ..control import SpringDamperLaw
from ..device import DeviceSpec, open_device
from ..envelope import GainsOutsideEnvelope, check_gains
from ..loop import ForcePulse, LoopOptions, LoopRun, run_law
from .registry import Setting, experiment

__all__ = [
    "Fig20Measurement",
    "Fig20Plan",
    "Fig21Item",
    "Fig21Plan",
    "device_serial",
    "fig20_ramps",
    "fig20_settings",
    "fig21_checks",
    "run_in_envelope",
]


class Fig20Measurement(NamedTuple):
    """One stability ramp of Fig. 20 and its predictions.

    Attributes
    ----------
    setting : Setting
        (B, f0, n) run.
    stands_for : list of (float or None, int)
        The (f0 [Hz], n) grid points this measurement stands for.
    result : StabilityRampResult
        The measured ramp.
    predicted_friction_K : float
        The experiment's own (friction-corrected) prediction from ``model`` [N/m].
    predicted_linear_K : float
        Inequality (21) from ``model`` [N/m].
    """

    setting: Setting
    stands_for: list[tuple[float | None, int]]
    result: Any
    predicted_friction_K: float
    predicted_linear_K: float


class Fig21Item(NamedTuple):
    """One Fig. 21 measurement.

    Attributes
    ----------
    kind : str
        ``"malicious-onset"`` (``result`` a malicious-touch onset search),
        ``"uncoupled-trial"`` or ``"malicious-trial"`` (a trial at fixed K with
        its record kept).
    setting : Setting
        (B, f0, n[, K]) run.
    result : object
        The experiment's result.
    predicted_K : float
        The onset it is compared against, (52) or (53) from ``model`` [N/m].
    """

    kind: str
    setting: Setting
    result: Any
    predicted_K: float


@dataclass(frozen=True)
class Fig20Plan:
    """Fig. 20: stability ramps at every (B [Ns/m], f0 [Hz], n) with the delay td_s [s].

    The impulse is the initial velocity ``impulse_velocity_m_s`` [m/s]; each
    ramp's bisection stops at ``rel_tol``.
    """

    B: tuple[float, ...] = (0.0, 0.5, 1.0)
    f0: tuple[float, ...] = (20.0, 30.0, 50.0, 100.0)
    n: tuple[int, ...] = (1, 2, 3)
    td_s: float = 0.005
    impulse_velocity_m_s: float = 1.0
    rel_tol: float = 2e-3
    note: str = "B = 0: no velocity estimate or filter, measured once for every (f0, n)"

    @classmethod
    def quick(cls) -> Fig20Plan:
        """The subset n = 2, f0 in {30, 100} Hz."""
        return cls(f0=(30.0, 100.0), n=(2,))

    def grid(self) -> dict[str, tuple]:
        """``{"B": ..., "f0": ..., "n": ...}`` for :func:`fig20_settings`."""
        return {"B": self.B, "f0": self.f0, "n": self.n}


@dataclass(frozen=True)
class Fig21Plan:
    """Fig. 21 at (f0 [Hz], n) with an encoder of resolution delta_m [m] and no delay.

    ``onset_B`` [Ns/m] are the dampings of the malicious-touch onset searches
    (tolerance ``rel_tol``); ``uncoupled_K`` and ``malicious_K`` [N/m] the
    fixed-K trials at ``trial_B`` [Ns/m], whose force records are kept.
    """

    delta_m: float = 0.0015
    f0: float = 30.0
    n: int = 1
    onset_B: tuple[float, ...] = (0.0, 0.1, 0.2, 0.4)
    trial_B: float = 0.2
    uncoupled_K: tuple[float, ...] = (150.0, 350.0)
    malicious_K: tuple[float, ...] = (30.0, 150.0)
    rel_tol: float = 1e-2

    @classmethod
    def quick(cls) -> Fig21Plan:
        """The onset searches at B in {0, 0.2} Ns/m only."""
        return cls(onset_B=(0.0, 0.2))

    @property
    def count(self) -> int:
        """How many items :func:`fig21_checks` yields."""
        return len(self.onset_B) + len(self.uncoupled_K) + len(self.malicious_K)


def fig20_settings(grid: Mapping[str, Sequence[Any]]) -> list[tuple[Setting, list]]:
    """The ramps of a grid ``{"B": ..., "f0": ..., "n": ...}``, with what each stands for."""
    pairs = [(f, n) for f in grid["f0"] for n in grid["n"]]
    out = [(Setting(B, f, n), [(f, n)]) for B in grid["B"] if B != 0.0 for f, n in pairs]
    if 0.0 in grid["B"]:
        out.insert(0, (Setting(0.0, None, 0), pairs))
    return out


def fig20_ramps(device: DeviceSpec, model: Any, plan: Fig20Plan) -> Iterator[Fig20Measurement]:
    """Run the stability ramp at every setting of ``plan`` on ``device``.

    Parameters
    ----------
    device : DeviceSpec
        Where the ramps run (with the plan's delay).
    model : DeviceModel
        The model the predictions come from (e.g. the identified one).
    plan : Fig20Plan
        The settings, impulse and tolerance.
    """
    ramp = experiment("stability")
    opts = ramp.options(impulse_velocity_m_s=plan.impulse_velocity_m_s, rel_tol=plan.rel_tol)
    for at, stands_for in fig20_settings(plan.grid()):
        result = ramp.run(device, at, opts, None, False)
        friction = ramp.predict(model, at, opts)
        linear = uncoupled_k_max(model, at.B, at.f0, at.n)
        yield Fig20Measurement(at, stands_for, result, friction, linear)


def fig21_checks(device: DeviceSpec, model: Any, plan: Fig21Plan) -> Iterator[Fig21Item]:
    """The Fig. 21 checks of ``plan`` on ``device``, in the order listed in the module."""
    f0, n, trial_B = plan.f0, plan.n, plan.trial_B
    touch, cycle = experiment("malicious-touch"), experiment("uncoupled-limit-cycle")
    touch_opts, cycle_opts = touch.options(rel_tol=plan.rel_tol), cycle.options()
    for B in plan.onset_B:
        at = Setting(B, f0, n)
        onset = touch.run(device, at, touch_opts, None, False)
        yield Fig21Item("malicious-onset", at, onset, touch.predict(model, at, touch_opts))
    lc_onset = uncoupled_lc_k_max(model, trial_B, f0, n)
    for K in plan.uncoupled_K:
        at = Setting(trial_B, f0, n, K)
        yield Fig21Item(
            "uncoupled-trial", at, cycle.run(device, at, cycle_opts, None, True), lc_onset
        )
    mal_onset = touch.predict(model, Setting(trial_B, f0, n), touch_opts)
    for K in plan.malicious_K:
        at = Setting(trial_B, f0, n, K)
        yield Fig21Item(
            "malicious-trial", at, touch.run(device, at, touch_opts, None, True), mal_onset
        )


def device_serial(device: DeviceSpec) -> str:
    """The serial ``device`` reports (its description, as the loop reads it)."""
    opened = open_device(device.uri)
    try:
        return str(opened.info().serial)
    finally:
        opened.shutdown()


def run_in_envelope(
    device: DeviceSpec,
    envelope: dict[str, Any],
    *,
    K: float,
    B: float,
    f0: float,
    n: int,
    impulse_Ns: float,
    duration_s: float,
    log_path: str | os.PathLike[str],
    log_header: dict[str, Any] | None = None,
) -> LoopRun:
    """Run Eq. (15) at (K [N/m], B [Ns/m], f0 [Hz], n) on the loop, inside ``envelope``.

    The envelope is checked against the opened device's serial before the first
    tick (:class:`~hapticrig.envelope.GainsOutsideEnvelope` if it refuses the
    gains); the run starts with the impulse ``impulse_Ns`` [N s] as the loop's
    force pulse, lasts ``duration_s`` [s] and logs every tick to ``log_path``.
    """

    def before_run(description: dict[str, Any]) -> dict[str, Any]:
        check = check_gains(envelope, K, B, f0, n, device_serial=description.get("serial"))
        if not check.inside:
            raise GainsOutsideEnvelope("; ".join(check.violations))
        return {"envelope": {"file": "gains.json", "model_hash": envelope["model_hash"]}}

    return run_law(
        device,
        lambda period_s: SpringDamperLaw(K=K, B=B, f0=f0, n=n, k=0, T=period_s),
        LoopOptions(duration_s=duration_s),
        excitation=ForcePulse.from_impulse(impulse_Ns=float(impulse_Ns)),
        log_path=log_path,
        log_header=log_header,
        before_run=before_run,
        keep_records=False,
    )
