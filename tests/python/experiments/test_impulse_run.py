"""Gains under repeated impulses (python/hapticrig/experiments/impulse_run.py)."""

from __future__ import annotations

import pytest

from hapticrig.analysis import uncoupled_k_max
from hapticrig.device import device_model
from hapticrig.envelope_export import export_region_envelope
from hapticrig.experiments.impulse_run import ImpulseRunOptions, run_with_impulses

DEVICE = "sim://phantom?td=0.005"


def test_gains_beyond_the_stability_boundary_grow_under_impulses_and_below_it_decay() -> None:
    # the detector is not blind: 1.3x the boundary with the same filter grows, while
    # 0.5x of it rings down after each impulse (decay ratio well under 0.5)
    m = device_model(DEVICE)
    rec = export_region_envelope(m, "B1", orders=(2,))["recommended"]
    B, f0, n = rec["B_Ns_per_m"], rec["f0_Hz"], rec["n"]
    k = uncoupled_k_max(m, B, f0, n)
    four_s = ImpulseRunOptions(duration_s=4.0)
    grows = run_with_impulses(DEVICE, 1.3 * k, B, f0, n, four_s)
    assert grows.unstable
    decays = run_with_impulses(DEVICE, 0.5 * k, B, f0, n, four_s)
    assert not decays.unstable and len(decays.decay_ratios) == 2
    assert max(decays.decay_ratios) < 0.5
    assert decays.t[-1] == pytest.approx(4.0, abs=0.01)
