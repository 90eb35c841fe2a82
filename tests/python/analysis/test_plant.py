"""G(z), the ZOH equivalent of G(s) (Eqs. 9, 10)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import signal

from hapticrig.analysis import HumanImpedance, PlantElements, zoh_plant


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


# -- plant elements (issue 14): structural mode and amplifier lag -------------------------
MODE = PlantElements(mode_f_hz=80.0, mode_zeta=0.05, mode_mass_ratio=0.3)
AMP = PlantElements(amp_bw_hz=300.0)
BOTH = PlantElements(mode_f_hz=450.0, mode_zeta=0.01, mode_mass_ratio=0.3, amp_bw_hz=800.0)
HAND = HumanImpedance(m_h=0.3, b_h=3.0, k_h=200.0)


def _absolute_state_space(m, b, human, el):
    """(A, B, C) in absolute positions (x1, v1, x2, v2, F_a), written out independently."""
    mh, bh, kh = human
    names = ["x1", "v1"] + (["x2", "v2"] if el.has_mode else []) + (["F"] if el.amp_bw_hz else [])
    ix = {n: i for i, n in enumerate(names)}
    A = np.zeros((len(names), len(names)))
    Bu = np.zeros(len(names))
    A[ix["x1"], ix["v1"]] = 1.0
    if el.has_mode:
        r, w = el.mode_mass_ratio, 2 * math.pi * el.mode_f_hz
        mu = r * (1 - r) * m
        km, bm, m1, m2 = w * w * mu, 2 * el.mode_zeta * w * mu, (1 - r) * m, r * m + mh
        A[ix["x2"], ix["v2"]] = 1.0
        A[ix["v1"], [ix["x1"], ix["v1"], ix["x2"], ix["v2"]]] = [-km, -bm - b, km, bm]
        A[ix["v1"]] /= m1
        A[ix["v2"], [ix["x1"], ix["v1"], ix["x2"], ix["v2"]]] = [km, bm, -km - kh, -bm - bh]
        A[ix["v2"]] /= m2
    else:
        m1 = m + mh
        A[ix["v1"], [ix["x1"], ix["v1"]]] = [-kh / m1, -(b + bh) / m1]
    if el.amp_bw_hz:
        wa = 2 * math.pi * el.amp_bw_hz
        A[ix["v1"], ix["F"]] = 1 / m1
        A[ix["F"], ix["F"]] = -wa
        Bu[ix["F"]] = wa
    else:
        Bu[ix["v1"]] = 1 / m1
    C = np.zeros(len(names))
    C[0] = 1.0
    return A, Bu, C


@pytest.mark.parametrize("el", [MODE, AMP, BOTH], ids=["mode", "amp", "mode+amp"])
@pytest.mark.parametrize("human", [HumanImpedance(), HAND], ids=["uncoupled", "coupled"])
def test_element_plant_matches_the_sampled_state_space(el, human):
    # G(z) = C (zI - Phi)^-1 Gamma of the absolute-position state, Phi = e^{AT}, from
    # scipy's ZOH: the factored offset form agrees to 1e-11 away from z = 1 (where the
    # reference's zI - Phi cancels), order = number of states.
    m, b, T = 0.25, 0.5, 1e-3
    A, Bu, C = _absolute_state_space(m, b, human, el)
    Phi, Gam, *_ = signal.cont2discrete((A, Bu[:, None], C[None, :], 0.0), T, "zoh")
    g = zoh_plant(m, b, T, human, el)
    assert g.order == A.shape[0] and g.zero_offsets.size == g.order - 1
    assert g.gain == g.b1 and g.elements == el
    for th in (0.05, 0.3, 2.0, 3.1):
        z = np.exp(1j * th)
        ref = C @ np.linalg.solve(z * np.eye(A.shape[0]) - Phi, Gam[:, 0])
        assert g.at_offset(np.array(z - 1)) == pytest.approx(ref, rel=1e-11)
        zi = 1 / z  # num/den in z^-1 describe the same G
        val = np.polyval(g.num[::-1], zi) / np.polyval(g.den[::-1], zi)
        assert val == pytest.approx(ref, rel=1e-10)


@pytest.mark.parametrize("el", [MODE, AMP, BOTH], ids=["mode", "amp", "mode+amp"])
@pytest.mark.parametrize("T", [1e-3, 1e-5])
def test_element_plant_matches_40_digits_near_z_equal_1(el, T):
    # At w T = 1e-4 double-precision zI - Phi has lost four digits; the offset form
    # built from E = A Gamma and expm1 of the eigenvalues keeps them (mpmath reference).
    import mpmath as mp
    from mp_reference import MpElementsLoop

    g = zoh_plant(0.25, 0.5, T, None, el)
    ref = MpElementsLoop(
        0.25, 0.5, T, 0, 1.0, None, 0, el.mode_f_hz, el.mode_zeta, el.mode_mass_ratio,
        el.amp_bw_hz, dps=40,
    )  # fmt: skip
    for th in (1e-4, 1e-2, 1.0, 3.0):
        val = complex(g.at_offset(np.array(np.expm1(1j * th))))
        assert val == pytest.approx(complex(ref.G(mp.expj(th))), rel=1e-13)


def test_uncoupled_mode_plant_keeps_the_exact_free_translation_pole():
    # Nothing holds the device: the rigid translation is a pole at z = 1 exactly.
    g = zoh_plant(0.25, 0.5, 1e-3, None, BOTH)
    assert g.pole_offsets[0] == 0.0


def test_coupled_static_compliance_is_the_mode_spring_in_series_with_the_hand():
    # At DC the motor moves F/k_h + F/k_m: the hand's spring and the mode spring in series.
    g = zoh_plant(0.25, 0.5, 1e-3, HAND, MODE)
    mu = 0.3 * 0.7 * 0.25
    km = (2 * math.pi * 80.0) ** 2 * mu
    assert g.at_offset(np.array(0j)).real == pytest.approx(1 / HAND.k_h + 1 / km, rel=1e-12)
    amp = zoh_plant(0.25, 0.5, 1e-3, HAND, AMP)  # a lag does not change the statics
    assert amp.at_offset(np.array(0j)).real == pytest.approx(1 / HAND.k_h, rel=1e-12)


def test_general_path_on_the_rigid_plant_reproduces_the_closed_form():
    # The state-space construction used for the elements, applied with no element, gives
    # the closed-form rigid G(z) (uncoupled and coupled) to 1e-12.
    from hapticrig.analysis.plant import _zoh_general

    for human in (HumanImpedance(), HAND, HumanImpedance(0.2, 2.0, 0.0)):
        for T in (1e-3, 1e-5):
            g = zoh_plant(0.25, 0.5, T, human)
            q = _zoh_general(0.25, 0.5, T, *human, PlantElements())
            assert q.gain == pytest.approx(g.b1, rel=1e-12)
            assert q.zero_offset == pytest.approx(g.zero_offset, rel=1e-12)
            for p in g.pole_offsets:  # the same poles (conjugates may come in either order)
                assert np.min(np.abs(q.pole_offsets - p)) <= 1e-10 * abs(p) + 1e-300
            W = np.expm1(1j * np.array([1e-4, 0.3, 3.0]))
            np.testing.assert_allclose(q.at_offset(W), g.at_offset(W), rtol=1e-12)


@pytest.mark.parametrize(
    ("el", "match"),
    [
        (
            PlantElements(80.0, 0.05, 1.2),
            r"mode_mass_ratio must be in \(0, 1\) \(handle mass / total mass\) with a mode, "
            r"got 1.2",
        ),
        (PlantElements(80.0, -0.1, 0.3), r"mode_zeta \(mode damping ratio\) must be non-negative"),
        (PlantElements(-5.0, 0.1, 0.3), r"mode_f_hz \(structural mode frequency\) must be non"),
        (PlantElements(0.0, 0.0, 0.0, -1.0), r"amp_bw_hz \(amplifier bandwidth\) must be non"),
    ],
)
def test_bad_plant_elements_are_rejected_by_name(el, match):
    with pytest.raises(ValueError, match=match):
        zoh_plant(0.25, 0.5, 1e-3, None, el)
