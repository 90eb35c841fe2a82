"""The paper's validation figures as sequences of registry experiments.

Each function runs one figure's experiments on a device, one setting at a time,
and yields each measurement with the predictions it is compared against, so a
caller (the demo) can record and report every item as it arrives:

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
    "Fig21Item",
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


def fig20_settings(grid: Mapping[str, Sequence[Any]]) -> list[tuple[Setting, list]]:
    """The ramps of a grid ``{"B": ..., "f0": ..., "n": ...}``, with what each stands for."""
    pairs = [(f, n) for f in grid["f0"] for n in grid["n"]]
    out = [(Setting(B, f, n), [(f, n)]) for B in grid["B"] if B != 0.0 for f, n in pairs]
    if 0.0 in grid["B"]:
        out.insert(0, (Setting(0.0, None, 0), pairs))
    return out


def fig20_ramps(
    device: DeviceSpec,
    model: Any,
    grid: Mapping[str, Sequence[Any]],
    *,
    impulse_velocity_m_s: float,
    rel_tol: float,
) -> Iterator[Fig20Measurement]:
    """Run the stability ramp at every setting of :func:`fig20_settings` on ``device``.

    Parameters
    ----------
    device : DeviceSpec
        Where the ramps run.
    model : DeviceModel
        The model the predictions come from (e.g. the identified one).
    grid : mapping
        ``B`` [Ns/m], ``f0`` [Hz] and ``n`` values.
    impulse_velocity_m_s : float
        v0 of the ramp's impulse [m/s].
    rel_tol : float
        The ramp's bisection tolerance.
    """
    ramp = experiment("stability")
    opts = ramp.options(impulse_velocity_m_s=impulse_velocity_m_s, rel_tol=rel_tol)
    for at, stands_for in fig20_settings(grid):
        result = ramp.run(device, at, opts, None, False)
        friction = ramp.predict(model, at, opts)
        linear = uncoupled_k_max(model, at.B, at.f0, at.n)
        yield Fig20Measurement(at, stands_for, result, friction, linear)


def fig21_checks(
    device: DeviceSpec,
    model: Any,
    *,
    f0: float,
    n: int,
    onset_B: Sequence[float],
    trial_B: float,
    uncoupled_K: Sequence[float],
    malicious_K: Sequence[float],
    rel_tol: float = 1e-2,
) -> Iterator[Fig21Item]:
    """The Fig. 21 checks on ``device`` at (f0 [Hz], n), in the order listed in the module.

    ``onset_B`` [Ns/m] are the dampings of the onset searches (tolerance
    ``rel_tol``); ``uncoupled_K`` and ``malicious_K`` [N/m] the fixed-K trials at
    ``trial_B`` [Ns/m].
    """
    touch, cycle = experiment("malicious-touch"), experiment("uncoupled-limit-cycle")
    touch_opts, cycle_opts = touch.options(rel_tol=rel_tol), cycle.options()
    for B in onset_B:
        at = Setting(B, f0, n)
        onset = touch.run(device, at, touch_opts, None, False)
        yield Fig21Item("malicious-onset", at, onset, touch.predict(model, at, touch_opts))
    lc_onset = uncoupled_lc_k_max(model, trial_B, f0, n)
    for K in uncoupled_K:
        at = Setting(trial_B, f0, n, K)
        yield Fig21Item(
            "uncoupled-trial", at, cycle.run(device, at, cycle_opts, None, True), lc_onset
        )
    mal_onset = touch.predict(model, Setting(trial_B, f0, n), touch_opts)
    for K in malicious_K:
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
