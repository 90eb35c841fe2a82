"""Rendering accuracy: effective stiffness and damping (Sec. III-C, Fig. 6)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hapticrig.analysis import effective_impedance


def test_low_frequency_limits_of_the_law(example):
    # K_eff -> K and B_eff -> B - K (T/2 + td) as w -> 0.
    K, B = 800.0, 5.0
    r = effective_impedance(example, K, B, 50.0, 2, np.array([1e-3]), include_device=False)
    assert r.K_eff[0] == pytest.approx(K, rel=1e-6)
    assert r.B_eff[0] == pytest.approx(B - K * (0.5e-3 + 3e-3), rel=1e-5)
    assert r.low_frequency_damping == pytest.approx(B - K * 3.5e-3)


def test_stiffness_bandwidth_is_sqrt_k_over_m(make_device):
    # With the device mass included, K_eff crosses zero near sqrt(K/m).
    dev = make_device(m=0.25, b=0.5, T=1e-4, td=0.0)
    K = 1000.0
    w = np.geomspace(1.0, 2000.0, 4000)
    r = effective_impedance(dev, K, 0.0, None, 0, w)
    crossing = w[np.argmax(r.K_eff < 0)]
    assert crossing == pytest.approx(math.sqrt(K / dev.m), rel=0.01)
    assert r.stiffness_bandwidth == pytest.approx(math.sqrt(K / dev.m))


def test_damping_bandwidth_is_the_filter_cutoff(make_device):
    # First-order filter: the rendered damping falls to half of B at w0.
    dev = make_device(T=1e-5, td=0.0)
    f0 = 20.0
    w0 = 2 * math.pi * f0
    r = effective_impedance(dev, 0.0, 4.0, f0, 1, np.array([w0]), include_device=False)
    assert r.B_eff[0] == pytest.approx(2.0, rel=1e-2)
    assert r.damping_bandwidth == pytest.approx(w0)


def test_non_positive_frequency_is_rejected(example):
    with pytest.raises(ValueError, match="interaction frequencies w must be positive"):
        effective_impedance(example, 1.0, 0.0, None, 0, np.array([0.0]))


def test_mode_spring_is_in_series_with_the_virtual_spring(make_device):
    # Seen from the handle at low frequency, the virtual spring K acts through the
    # mode's spring k_m: K_eff -> K k_m / (K + k_m); a very stiff mode is the rigid device.
    K, B = 300.0, 2.0
    dev = make_device(td=1e-3, mode_f_hz=80.0, mode_zeta=0.05, mode_mass_ratio=0.3)
    km = (2 * math.pi * 80.0) ** 2 * 0.3 * 0.7 * dev.m
    r = effective_impedance(dev, K, B, 50.0, 2, np.array([1e-4]))
    assert r.K_eff[0] == pytest.approx(K * km / (K + km), rel=1e-6)
    w = np.array([5.0, 50.0, 300.0])
    rigid = effective_impedance(make_device(td=1e-3), K, B, 50.0, 2, w)
    stiff = make_device(td=1e-3, mode_f_hz=1e6, mode_zeta=0.05, mode_mass_ratio=0.3)
    s = effective_impedance(stiff, K, B, 50.0, 2, w)
    np.testing.assert_allclose(s.K_eff, rigid.K_eff, rtol=1e-6)
    np.testing.assert_allclose(s.B_eff, rigid.B_eff, rtol=1e-6)


def test_amplifier_lag_delays_the_rendered_spring(make_device):
    # The lag w_a/(jw + w_a) adds the delay 1/w_a to the law at low frequency:
    # B_eff -> B - K (T/2 + td + 1/w_a).
    K, B, f_a = 800.0, 5.0, 300.0
    dev = make_device(td=3e-3, amp_bw_hz=f_a)
    r = effective_impedance(dev, K, B, 50.0, 2, np.array([1e-3]), include_device=False)
    assert r.K_eff[0] == pytest.approx(K, rel=1e-6)
    assert r.B_eff[0] == pytest.approx(B - K * (0.5e-3 + 3e-3 + 1 / (2 * math.pi * f_a)), rel=1e-5)
