"""G(z), the ZOH equivalent of G(s) (Eqs. 9, 10)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import signal

from hapticrig.analysis import HumanImpedance, zoh_plant


def test_uncoupled_plant_matches_partial_fraction_formula():
    # ZOH of 1/(m s^2 + b s): G(z) = (1/b) [T/(z-1) - tau (1-p)/(z-p)], tau = m/b, p = e^{-T/tau}.
    m, b, T = 0.25, 0.5, 1e-3
    g = zoh_plant(m, b, T)
    tau, p = m / b, math.exp(-b * T / m)
    for z in (0.3 + 0.4j, -0.9, np.exp(0.01j), np.exp(2.5j)):
        ref = (T / (z - 1) - tau * (1 - p) / (z - p)) / b
        assert g.at_offset(z - 1) == pytest.approx(ref, rel=1e-12)
    assert g.pole_offsets[1].real == pytest.approx(p - 1, rel=1e-13)


def test_coupled_plant_matches_scipy_zoh():
    m, b, T = 0.1, 0.2, 1e-3
    h = HumanImpedance(m_h=0.3, b_h=3.0, k_h=400.0)
    g = zoh_plant(m, b, T, h)
    num, den, _ = signal.cont2discrete(([1.0], [m + h.m_h, b + h.b_h, h.k_h]), T, "zoh")
    z = np.exp(1j * np.array([0.05, 0.5, 2.0]))
    ref = np.polyval(num.ravel(), z) / np.polyval(den, z)
    np.testing.assert_allclose(g.at_offset(z - 1), ref, rtol=1e-9)
    # Static compliance of the coupled plant is 1/k_h.
    assert g.at_offset(np.array(1e-12 + 0j)).real == pytest.approx(1 / h.k_h, rel=1e-6)


def test_plant_numerator_and_denominator_in_inverse_z_agree_with_offset_form():
    g = zoh_plant(0.094, 0.1, 1e-3)
    z = np.exp(0.3j)
    zi = 1 / z
    val = np.polyval(g.num[::-1], zi) / np.polyval(g.den[::-1], zi)
    assert val == pytest.approx(g.at_offset(z - 1), rel=1e-10)


def test_negative_human_stiffness_is_rejected():
    with pytest.raises(ValueError, match="human stiffness k_h must be non-negative, got -1.0 N/m"):
        zoh_plant(0.1, 0.1, 1e-3, HumanImpedance(0.0, 0.0, -1.0))
