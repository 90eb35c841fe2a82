"""Sampled-data passivity (Inequalities 13, 16, 17)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hapticrig.analysis import (
    passivity_damping_coefficient,
    passivity_function,
    passivity_k_interval,
    sampled_data_passive,
    spring_damper_q,
)


@pytest.mark.parametrize(("K", "B"), [(100.0, 0.04), (100.0, -0.04), (50.0, 0.07), (20.0, -0.085)])
def test_no_delay_no_filter_reduces_to_colgate_schenkel(make_device, K, B):
    # Inequality (17): b > K T/2 + |B|, exactly, for either sign of B.
    dev = make_device(m=0.1, b=0.1, T=1e-3, td=0.0)
    q = spring_damper_q(K, B, None, 0, 0, 1e-3)
    res = sampled_data_passive(dev, q)
    assert res.required_damping == pytest.approx(K * 1e-3 / 2 + abs(B), rel=1e-9)
    assert res.passive == (0.1 > K * 1e-3 / 2 + abs(B))


def test_pure_spring_with_delay_needs_k_times_total_delay(example):
    # (16) at B = 0: b > K (T/2 + td); the passive range is K < b/(T/2 + td) = 142.86 N/m.
    lo, hi = passivity_k_interval(example, 0.0, None, 0)
    assert hi == pytest.approx(0.5 / 0.0035, rel=1e-9)
    assert lo < 0


def test_omega_to_zero_limit_is_analytic():
    q = spring_damper_q(300.0, 2.0, 40.0, 2, 3, 1e-3)
    at0 = passivity_function(q, np.array([0.0]))[0]
    near = passivity_function(q, np.array([1e-7]))[0]
    assert at0 == pytest.approx(300.0 * (0.5e-3 + 3e-3) - 2.0, rel=1e-12)
    assert near == pytest.approx(at0, rel=1e-6)


def test_damping_coefficient_is_one_for_negative_damping():
    # Fig. 8: for B < 0, g = 1 whatever the sample time, delay and filter.
    for T, td, f0, n in [(1e-3, 0.0, 50.0, 1), (1e-3, 3e-3, 20.0, 4), (1e-4, 1e-3, 200.0, 2)]:
        assert passivity_damping_coefficient(T, td, f0, n, sign=-1) == pytest.approx(1.0, rel=1e-9)


def test_damping_coefficient_for_positive_damping_follows_fig8():
    # Fig. 8 / Sec. IV-A: for B > 0 the passive range of damping grows (g shrinks)
    # with lower cut-off, lower delay and smaller sample time; g = 1 without a filter.
    assert passivity_damping_coefficient(1e-3, 0.0, None, 0) == pytest.approx(1.0, rel=1e-12)
    g = [passivity_damping_coefficient(1e-3, 3e-3, f0, 1) for f0 in (5.0, 20.0, 50.0, 200.0)]
    assert all(a < b for a, b in zip(g, g[1:], strict=False)) and g[-1] < 1.0
    for n in (1, 2):
        no_delay = passivity_damping_coefficient(1e-3, 0.0, 50.0, n)
        delay = passivity_damping_coefficient(1e-3, 3e-3, 50.0, n)
        fast = passivity_damping_coefficient(1e-4, 0.0, 50.0, n)
        assert fast < no_delay < delay < 1.0


def test_supremum_is_not_missed_between_grid_points(example):
    # The refined supremum equals a brute-force 400 001-point evaluation.
    q = spring_damper_q(120.0, 0.8, 30.0, 2, 3, 1e-3)
    res = sampled_data_passive(example, q)
    theta = np.linspace(0.0, math.pi, 400_001)
    brute = float(np.max(passivity_function(q, theta)))
    assert res.required_damping >= brute - 1e-12
    assert res.required_damping == pytest.approx(brute, rel=1e-7)


def test_delay_that_is_not_whole_samples_is_rejected():
    with pytest.raises(ValueError, match="delay td = 0.0025 s is not a whole number of samples"):
        passivity_damping_coefficient(1e-3, 2.5e-3, 50.0, 1)


def test_passivity_result_says_where_13_holds_with_plant_elements(make_device):
    # Rigid: exact (no scope note). Mode: (13) holds at the motor node, sufficient at
    # the handle, and the number is that of the rigid device (the mass does not enter).
    # Amplifier lag: not in (13), so marked "rigid model only".
    q = spring_damper_q(200.0, 2.0, 50.0, 2, 0, 1e-3)
    rigid = sampled_data_passive(make_device(), q)
    assert rigid.scope == ""
    mode = sampled_data_passive(make_device(mode_f_hz=80.0, mode_zeta=0.05, mode_mass_ratio=0.3), q)
    assert mode.scope.startswith("mode: general, sufficient")
    assert mode.required_damping == rigid.required_damping
    amp = sampled_data_passive(make_device(amp_bw_hz=300.0), q)
    assert amp.scope.startswith("amplifier lag: rigid model only")
