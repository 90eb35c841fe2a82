"""The impulse run (python/hapticrig/experiments/impulse_run.py): fixed gains kicked
every few seconds, each response judged for decay and for a limit cycle."""

from __future__ import annotations

import numpy as np
import pytest

from hapticrig.analysis.stability import uncoupled_k_max
from hapticrig.experiments import ImpulseRunOptions, device_model, run_with_impulses

DEVICE = "sim://phantom?td=0.005"


def test_gains_inside_the_boundary_ring_down_after_every_kick() -> None:
    # Half the boundary (21) of B = 0.5, f0 = 30 Hz, n = 2: each of the five kicks
    # (alternating m v0 = 28 mN s) rings down to under half its first-second peak.
    k = 0.5 * uncoupled_k_max(device_model(DEVICE), 0.5, 30.0, 2)
    r = run_with_impulses(DEVICE, k, 0.5, 30.0, 2)
    assert r.stop_reason == "completed" and not r.unstable and not r.limit_cycle
    assert len(r.decay_ratios) == 5 and max(r.decay_ratios) < 0.5
    assert r.t.size == 10_000 and np.all(np.isfinite(r.x_hat))
    # the kicks alternate: the first pushes forward, the second back
    assert r.x_hat[:500].max() > 0 and r.x_hat[2000:2500].min() < 0
    d = r.to_dict(keep_every=100)
    assert len(d["t"]) == 100 and d["K"] == pytest.approx(k)


def test_gains_beyond_the_boundary_are_unstable_without_friction() -> None:
    # 1.5 x (21) on the frictionless device: the ring grows after the first kick.
    # (With the Phantom's friction the same K is stable at this kick's amplitude:
    # the friction-corrected boundary at 0.3 m/s lies above it.)
    frictionless = DEVICE + "&c=0"
    k = 1.5 * uncoupled_k_max(device_model(frictionless), 0.5, 30.0, 2)
    r = run_with_impulses(frictionless, k, 0.5, 30.0, 2, ImpulseRunOptions(duration_s=4.0))
    assert r.unstable
    assert r.stop_reason == "instability" or max(r.decay_ratios) > 0.5
    friction = run_with_impulses(DEVICE, k, 0.5, 30.0, 2, ImpulseRunOptions(duration_s=4.0))
    assert not friction.unstable


def test_bad_spacing_is_named() -> None:
    with pytest.raises(ValueError, match=r"every_s > 0 and duration_s >= every_s"):
        run_with_impulses(DEVICE, 50.0, 0.5, 30.0, 2, ImpulseRunOptions(every_s=20.0))
