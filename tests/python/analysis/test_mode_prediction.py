"""The general plant predicts the simulator's stability boundary on a device with a mode.

Physics: the Phantom with an 80 Hz structural mode (zeta 0.05, 30 % of the mass on
the handle side) and no Coulomb friction. The loop's encoder is on the motor side,
so the uncoupled loop sees G(z) of the two-mass plant, not 1/(m s^2 + b s). The
stability ramp (experiments.measure_uncoupled_k_max) measures K_max on sim://,
whose plant integrates the mode exactly; the prediction from the true model's
elements must be within 2 % of it at four (B, f0, n) settings, while the rigid
model (same m, b, T, td) misses it by more. Run with -s to see the table.
"""

from __future__ import annotations

import pytest

import hapticrig as hr
from hapticrig.analysis import uncoupled_k_max
from hapticrig.experiments import measure_uncoupled_k_max
from hapticrig.experiments.trials import device_model

DEVICE = "sim://phantom?mode_f_hz=80&mode_zeta=0.05&mode_mass_ratio=0.3&c=0"
SETTINGS = [(2.0, 50.0, 2), (5.0, 30.0, 2), (1.0, 200.0, 3), (0.5, 100.0, 1)]


def _rigid(model) -> hr.DeviceModel:
    return hr.DeviceModel(
        m=model.m, b=model.b, c=model.c, delta=model.delta, T=model.T, td=model.td
    )


def test_mode_model_predicts_the_measured_uncoupled_boundary_within_2_percent():
    model = device_model(DEVICE)
    assert model.mode_f_hz == 80.0 and model.c == 0.0
    rigid = _rigid(model)
    rows = []
    for B, f0, n in SETTINGS:
        measured = measure_uncoupled_k_max(DEVICE, B, f0, n).measured_K_max
        k_true = uncoupled_k_max(model, B, f0, n)
        k_rigid = uncoupled_k_max(rigid, B, f0, n)
        rows.append((B, f0, n, measured, k_true, k_rigid))
    print(f"\n{DEVICE}")
    print(" B [Ns/m]  f0 [Hz]  n   measured [N/m]  mode model (err)     rigid model (err)")
    for B, f0, n, meas, kt, kr in rows:
        print(
            f"{B:8.2f} {f0:8.1f} {n:3d} {meas:14.2f} {kt:10.2f} ({100 * (kt / meas - 1):+6.3f} %)"
            f" {kr:10.2f} ({100 * (kr / meas - 1):+6.3f} %)"
        )
    for B, f0, n, meas, kt, kr in rows:
        assert kt == pytest.approx(meas, rel=0.02), (B, f0, n)
        assert abs(kr / meas - 1) > abs(kt / meas - 1), (B, f0, n)


def test_a_lightly_damped_mode_ring_is_skipped_before_the_growth_is_judged():
    """zeta = 0.02: the loop's low-frequency pair decays with tau = 0.29 s (18 boundary
    periods); judged after the default 2 periods its ring hid the growth (845 N/m was
    measured for a 645 N/m boundary). The ramp skips 5 tau of it and measures the
    boundary the mode model predicts."""
    device = "sim://phantom?mode_f_hz=60&mode_zeta=0.02&mode_mass_ratio=0.5&c=0&td=0.001"
    model = device_model(device)
    r = measure_uncoupled_k_max(device, 2.0, 50.0, 2)
    assert r.measured_K_max == pytest.approx(uncoupled_k_max(model, 2.0, 50.0, 2), rel=0.02)


def test_the_settle_options_are_checked():
    from hapticrig.experiments import StabilityRampOptions

    with pytest.raises(ValueError, match="settle_time_constants must be >= 0"):
        measure_uncoupled_k_max(
            DEVICE, 2.0, 50.0, 2, StabilityRampOptions(settle_time_constants=-1)
        )
    with pytest.raises(ValueError, match=r"max_skip_periods must be finite and >= skip_periods"):
        measure_uncoupled_k_max(DEVICE, 2.0, 50.0, 2, StabilityRampOptions(max_skip_periods=1.0))
