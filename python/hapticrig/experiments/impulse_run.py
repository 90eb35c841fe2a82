"""Impulse run: fixed gains rendered for a while, kicked by an impulse every few seconds.

Protocol (one trial): the spring-damper law of Eq. (15) at fixed K, B, f0, n
runs for ``duration_s``; every ``every_s`` an impulse worth ``m v0`` [N s]
is added to the law's command as a one-sample force pulse (alternating
sign). Each window between impulses is judged twice:

* *decay*: the peak |x_hat| (about the window's rest position) of the
  window's last half second over that of its first second must stay below
  0.5, otherwise the response did not decay (unstable);
* *limit cycle*: :func:`~hapticrig.experiments.detectors.detect_sustained_oscillation`
  on the window's second half must find no sustained bounded oscillation.

A stop of the loop's safety monitor (instability) counts as unstable. The
pulses ride on the law (a Python :class:`hapticrig.ControlLaw` around the
C++ spring-damper), so the run needs a clock the Python law can keep: the
lockstep clock of a simulated device.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..control import ControlLaw
from ..device import DeviceSpec
from .detectors import detect_sustained_oscillation
from .laws import LawSpec
from .trials import run_trial, spring_damper

__all__ = ["ImpulseRunOptions", "ImpulseRunResult", "KickedLaw", "run_with_impulses"]


class KickedLaw(ControlLaw):
    """A law plus a one-sample force pulse at given ticks: F = law(x_hat) + kick[tick] [N]."""

    def __init__(self, inner: Any, kicks: dict[int, float]) -> None:
        super().__init__()
        self._inner = inner
        self._kicks = kicks
        self._tick = 0
        self.K = float(getattr(inner, "K", 0.0))

    def update(self, x_hat: float) -> float:
        force = self._inner.update(x_hat) + self._kicks.get(self._tick, 0.0)
        self._tick += 1
        return force

    def reset(self) -> None:
        self._inner.reset()
        self._tick = 0


@dataclass(frozen=True)
class ImpulseRunOptions:
    """Settings of the impulse run (units in the names; defaults stated).

    Attributes
    ----------
    duration_s : float
        Run length [s] (default 10).
    every_s : float
        Time between impulses [s] (default 2).
    impulse_velocity_m_s : float
        Each impulse is worth m v0 [N s]; v0 [m/s] (default 0.3).
    """

    duration_s: float = 10.0
    every_s: float = 2.0
    impulse_velocity_m_s: float = 0.3


@dataclass(frozen=True)
class ImpulseRunResult:
    """A run of fixed gains with repeated impulses.

    Attributes
    ----------
    K, B, f0, n
        The law: stiffness [N/m], damping [Ns/m], cut-off [Hz], filter order.
    unstable : bool
        Some impulse response did not decay, the state became non-finite, or
        the safety monitor stopped the run.
    limit_cycle : bool
        A sustained bounded oscillation was detected after some impulse.
    decay_ratios : list of float
        Per impulse: peak |x_hat| of the window's last half second / of its first second.
    cycle_reasons : list of str
        The limit-cycle detector's verdict per impulse.
    stop_reason : str
        Why the loop ended.
    t, x_hat, F_a : numpy.ndarray
        The record [s, m, N].
    """

    K: float
    B: float
    f0: float
    n: int
    unstable: bool
    limit_cycle: bool
    decay_ratios: list[float]
    cycle_reasons: list[str]
    stop_reason: str
    t: np.ndarray
    x_hat: np.ndarray
    F_a: np.ndarray

    def to_dict(self, keep_every: int = 10) -> dict[str, Any]:
        """JSON-ready dictionary, the record thinned to every ``keep_every``-th sample."""
        return {
            "K": self.K,
            "B": self.B,
            "f0": self.f0,
            "n": self.n,
            "unstable": self.unstable,
            "limit_cycle": self.limit_cycle,
            "decay_ratios": list(self.decay_ratios),
            "cycle_reasons": list(self.cycle_reasons),
            "stop_reason": self.stop_reason,
            "t": self.t[::keep_every].tolist(),
            "x_hat": self.x_hat[::keep_every].tolist(),
            "F_a": self.F_a[::keep_every].tolist(),
        }


def run_with_impulses(
    device: str | os.PathLike[str] | DeviceSpec,
    K: float,
    B: float,
    f0: float,
    n: int,
    options: ImpulseRunOptions | None = None,
    *,
    law: LawSpec | None = None,
) -> ImpulseRunResult:
    """Render the gains on ``device`` with an impulse every ``every_s`` seconds.

    Parameters
    ----------
    device : str, path-like or DeviceSpec
    K, B : float
        Virtual stiffness [N/m] and damping [Ns/m].
    f0 : float
        Cut-off [Hz].
    n : int
        Filter order.
    options : ImpulseRunOptions, optional
    law : LawSpec, optional
        Another law family at these gains (e.g. the unilateral wall); default Eq. (15).

    Returns
    -------
    ImpulseRunResult

    Raises
    ------
    ValueError
        Non-positive duration or spacing, or spacing longer than the run.
    """
    o = options or ImpulseRunOptions()
    if not (o.every_s > 0 and o.duration_s >= o.every_s):
        raise ValueError(
            f"impulse run needs every_s > 0 and duration_s >= every_s, got every_s = "
            f"{o.every_s} s, duration_s = {o.duration_s} s"
        )
    spec = DeviceSpec.parse(device)
    model = spec.model()
    T = float(model.T)
    steps = int(round(o.every_s / T))
    count = int(round(o.duration_s / o.every_s))
    kick = float(model.m) * o.impulse_velocity_m_s / T
    kicks = {i * steps: (1 if i % 2 == 0 else -1) * kick for i in range(count)}
    inner = (
        spring_damper(model, K, B, f0, n)
        if law is None
        else law.with_gains(K, B, f0, n).build(float(model.T))
    )
    kicked = KickedLaw(inner, kicks)
    rec = run_trial(spec, kicked, duration_s=o.duration_s, header={"impulses": count})
    t, xh = rec.t, rec.x_hat
    ratios: list[float] = []
    reasons: list[str] = []
    unstable = rec.stop_reason == "instability" or not bool(np.all(np.isfinite(xh)))
    cycle = False
    one_s = int(round(1.0 / T))
    for i in range(count):
        seg = slice(i * steps, min((i + 1) * steps, len(t)))
        if t[seg].size == 0:
            break
        x = xh[seg] - np.median(xh[seg][-one_s // 4 :])
        first = float(np.max(np.abs(x[:one_s])))
        last = float(np.max(np.abs(x[-one_s // 2 :])))
        ratio = last / first if first > 0 else 0.0
        ratios.append(ratio)
        unstable |= ratio > 0.5
        det = detect_sustained_oscillation(
            t[seg], xh[seg], delta_m=float(model.delta), skip_s=0.5 * o.every_s
        )
        reasons.append(det.reason)
        cycle |= bool(det.limit_cycle)
    return ImpulseRunResult(
        float(K),
        float(B),
        float(f0),
        int(n),
        bool(unstable),
        cycle,
        ratios,
        reasons,
        rec.stop_reason,
        t,
        xh,
        rec.F_a,
    )
