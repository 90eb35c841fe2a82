"""Uncoupled and coupled stability (Inequalities 21-23, Fig. 10)."""

from __future__ import annotations

import math
import warnings

import control
import numpy as np
import pytest

from hapticrig.analysis import (
    PAPER_GRID,
    BoundaryPrecisionError,
    HumanImpedance,
    batched_uncoupled_k_max,
    coulomb_equivalent_damping,
    coupled_k_max,
    coupled_stability,
    law_stability,
    lti_q,
    spring_damper_q,
    stable_k_intervals,
    uncoupled_k_max,
    uncoupled_stability,
    zoh_plant,
)
from hapticrig.analysis.stability import _loop


def _z_poles(dev, K, B, f0, n):
    """Closed-loop poles from the expanded polynomials in z^-1 (an independent path)."""
    g = zoh_plant(dev.m, dev.b, dev.T)
    q = spring_damper_q(K, B, f0, n, dev.delay_samples(), dev.T)
    P = np.polynomial.polynomial
    char = P.polyadd(P.polymul(g.den, q.den), P.polymul(g.num, q.num))
    return np.roots(np.trim_zeros(char, "b"))


@pytest.mark.parametrize(("B", "f0", "n"), [(5.26, 50.0, 3), (14.74, 80.0, 4), (0.0, None, 0)])
def test_boundary_separates_stable_from_unstable_poles(example, B, f0, n):
    k_max = uncoupled_k_max(example, B, f0, n)
    inside = np.max(np.abs(_z_poles(example, k_max * (1 - 1e-5), B, f0, n)))
    outside = np.max(np.abs(_z_poles(example, k_max * (1 + 1e-5), B, f0, n)))
    assert inside < 1.0 < outside


def test_table1_stability_limits_at_the_paper_nodes(example):
    # Table I: B1 = 1063 N/m at B = 5.26, w0 = 314 (f0 = 50 Hz), n = 3 is the
    # uncoupled-stability limit there; at the B2 node it is just above 1892 N/m.
    assert uncoupled_k_max(example, 100 / 19, 50.0, 3) == pytest.approx(1063.0, rel=5e-3)
    assert uncoupled_k_max(example, 280 / 19, 80.0, 4) == pytest.approx(1892.0, rel=5e-3)


@pytest.mark.parametrize(
    ("m", "b", "T", "td", "B"), [(1.0, 1.0, 1e-4, 1e-3, 2.0), (2.0, 0.5, 1e-5, 1e-4, 1.0)]
)
def test_fast_sampling_limit_eq23(make_device, m, b, T, td, B):
    # Large dimensionless inertia, no filter: b + B > K (T/2 + td) to within 0.1 %.
    dev = make_device(m=m, b=b, T=T, td=td)
    assert uncoupled_k_max(dev, B, None, 0) == pytest.approx((b + B) / (T / 2 + td), rel=1e-3)


def test_gain_margin_and_phase_crossover(example):
    res = uncoupled_stability(example, 500.0, 5.26, 50.0, 3)
    assert res.stable and res.gain_margin == pytest.approx(res.k_max / 500.0)
    # At w*, the loop L(z) = K G z^-k / (1 + G Q_B) (Eq. 22) is real and equals -1/GM.
    T = example.T
    z = np.exp(1j * res.w_star * T)
    g = zoh_plant(example.m, example.b, T).at_offset(z - 1)
    qb = spring_damper_q(0.0, 5.26, 50.0, 3, 3, T).at(z)
    L = 500.0 * g * z**-3 / (1 + g * qb)
    assert L == pytest.approx(-1.0 / res.gain_margin, rel=1e-9, abs=1e-12)
    assert uncoupled_stability(example, 1.2 * res.k_max, 5.26, 50.0, 3).stable is False


@pytest.mark.filterwarnings("ignore:stability_margins")
def test_gain_margin_agrees_with_python_control(example):
    T = example.T
    g = zoh_plant(example.m, example.b, T)
    q = spring_damper_q(1.0, 5.26, 50.0, 3, 3, T)
    # L(z) with K = 1: num/den in powers of z (python-control convention).
    P = np.polynomial.polynomial
    qb = spring_damper_q(0.0, 5.26, 50.0, 3, 3, T)
    num = P.polymul(g.num, np.concatenate([np.zeros(3), q.den]))
    den = P.polyadd(P.polymul(g.den, qb.den), P.polymul(g.num, qb.num))
    size = max(num.size, den.size)
    # sum_i a_i z^-i times z^(size-1): the z^-1 coefficients are the descending z ones.
    num = np.pad(num, (0, size - num.size))
    den = np.pad(den, (0, size - den.size))
    gm, _pm, wcg, _wcp = control.margin(control.tf(num, den, T))
    res = uncoupled_stability(example, 1.0, 5.26, 50.0, 3)
    assert res.gain_margin == pytest.approx(gm, rel=1e-6)
    assert res.w_star == pytest.approx(wcg, rel=1e-6)


def test_batched_boundaries_equal_the_scalar_ones(example):
    Bs = PAPER_GRID.B[::4]
    for f0 in (30.0, 250.0):
        lp = _loop(example, 0.0, f0, 2)
        P = lp.P1[None, :] + Bs[:, None] * lp.P2[None, :]
        R = np.repeat(lp.R[None, :], Bs.size, axis=0)
        k, ok = batched_uncoupled_k_max(P, R)
        ref = [uncoupled_k_max(example, b, f0, 2) for b in Bs]
        assert ok.all()
        np.testing.assert_allclose(k, ref, rtol=1e-9)


def test_extra_damping_is_the_same_boundary_with_larger_b(make_device):
    # Coulomb friction c at velocity amplitude V acts like b + 4c/(pi V).
    dev = make_device(b=0.5, c=0.1, td=3e-3)
    extra = coulomb_equivalent_damping(0.1, 0.02)
    assert extra == pytest.approx(4 * 0.1 / (math.pi * 0.02))
    heavier = make_device(b=0.5 + extra, c=0.1, td=3e-3)
    a = uncoupled_k_max(dev, 2.0, 40.0, 2, extra_damping=extra)
    assert a == pytest.approx(uncoupled_k_max(heavier, 2.0, 40.0, 2), rel=1e-12)
    assert a > uncoupled_k_max(dev, 2.0, 40.0, 2)


def test_strong_negative_damping_has_no_stable_stiffness(example):
    assert uncoupled_k_max(example, -5.0, 50.0, 1) == 0.0
    assert stable_k_intervals(example, -5.0, 50.0, 1) == []


def test_human_coupling_fig10(example):
    # Fig. 10: a pure spring is close to the worst case (less stable than uncoupled),
    # a realistic spring-damper human aids stability.
    unc = uncoupled_k_max(example, 5.26, 50.0, 3)
    spring = coupled_k_max(example, 5.26, 50.0, 3, HumanImpedance(0.0, 0.0, 300.0))
    grasp = coupled_k_max(example, 5.26, 50.0, 3, HumanImpedance(0.2, 5.0, 300.0))
    assert spring < unc < grasp


def test_coupled_boundary_is_a_pole_crossing(example):
    h = HumanImpedance(0.2, 5.0, 300.0)
    k = coupled_k_max(example, 5.26, 50.0, 3, h)
    T = example.T
    g = zoh_plant(example.m, example.b, T, h)
    for scale, expect in ((1 - 1e-5, True), (1 + 1e-5, False)):
        q = spring_damper_q(k * scale, 5.26, 50.0, 3, 3, T)
        assert law_stability(example, q, human=h).stable is expect
    assert g.det_E != 0.0


def test_general_law_stability_and_gain_margin(example):
    # A general law: the same spring-damper given as num/den; its gain margin scales
    # the whole law, so c Q is stable just below c = GM and unstable just above.
    q = spring_damper_q(900.0, 5.26, 50.0, 3, 3, example.T)
    gen = law_stability(example, lti_q(q.num, q.den, example.T))
    assert gen.stable == uncoupled_stability(example, 900.0, 5.26, 50.0, 3).stable
    for scale, expect in ((1 - 1e-5, True), (1 + 1e-5, False)):
        c = gen.gain_margin * scale
        assert law_stability(example, lti_q(c * q.num, q.den, example.T)).stable is expect


def test_fractional_delay_is_rejected_with_the_fix(make_device):
    dev = make_device(td=2.5e-3)
    with pytest.raises(ValueError, match=r"td = 0.0025 s is not a whole number of samples"):
        uncoupled_k_max(dev, 1.0, 50.0, 1)


def test_mutated_model_is_revalidated(make_device):
    dev = make_device()
    dev.m = -0.2
    with pytest.raises(ValueError, match="mass m must be positive, got -0.2 kg"):
        uncoupled_k_max(dev, 1.0, 50.0, 1)
    dev = make_device()
    dev.T = float("nan")
    with pytest.raises(ValueError, match="sample period T must be a finite number, got nan s"):
        uncoupled_k_max(dev, 1.0, 50.0, 1)


def test_no_warning_for_ordinary_devices(example):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        uncoupled_k_max(example, 5.0, 50.0, 2)


def test_a_clamped_handle_grounds_the_mode_spring(make_device):
    # Coupled stability (22) with a structural mode: a hand of 1e6 kg and 1e8 Ns/m holds
    # the handle still, so the loop sees the motor-side mass on the mode's spring-damper
    # to ground, G = 1/((1 - r) m s^2 + (b + b_m) s + k_m); the boundaries agree to 1e-5.
    m, r, f, zeta = 0.25, 0.3, 80.0, 0.05
    dev = make_device(td=1e-3, mode_f_hz=f, mode_zeta=zeta, mode_mass_ratio=r)
    w, mu = 2 * math.pi * f, r * (1 - r) * m
    km, bm = w * w * mu, 2 * zeta * w * mu
    motor = make_device(m=(1 - r) * m, b=dev.b + bm, td=1e-3)
    held = coupled_k_max(dev, 2.0, 50.0, 2, HumanImpedance(1e6, 1e8, 0.0))
    grounded = coupled_k_max(motor, 2.0, 50.0, 2, HumanImpedance(0.0, 0.0, km))
    assert held == pytest.approx(grounded, rel=1e-5)


def test_a_heavy_free_hand_is_limited_by_the_slow_negative_damping(make_device):
    # Held by a free 1e6 kg mass (no damping), device and hand swing slowly on the
    # virtual spring K in series with the mode spring k_m. Quasi-statically the motor
    # moves v1 = k_m/(K + k_m) v2 and the mode spring stretches by K/(K + k_m) v2, so
    # the cycle's damping (b + B - K (T/2 + td)) (k_m/(K+k_m))^2 + b_m (K/(K+k_m))^2
    # vanishes at the boundary, at w* = sqrt(K k_m / (K + k_m) / m_h).
    dev = make_device(td=1e-3, mode_f_hz=80.0, mode_zeta=0.05, mode_mass_ratio=0.3)
    res = coupled_stability(dev, 100.0, 2.0, 50.0, 2, HumanImpedance(1e6, 0.0, 0.0))
    w, mu = 2 * math.pi * 80.0, 0.3 * 0.7 * dev.m
    km, bm, tau = w * w * mu, 2 * 0.05 * w * mu, 0.5e-3 + 1e-3
    K = (dev.b + 2.0) / tau
    for _ in range(20):  # b + B - K tau + b_m (K/k_m)^2 = 0
        K = (dev.b + 2.0 + bm * (K / km) ** 2) / tau
    assert res.k_max == pytest.approx(K, rel=1e-3)
    assert res.w_star == pytest.approx(math.sqrt(K * km / (K + km) / 1e6), rel=1e-2)


def test_general_law_path_agrees_with_the_spring_damper_boundary_on_a_mode(make_device):
    # law_stability (expanded den_G den_Q + num_G num_Q in z^-1) and the bilinear K
    # boundary are independent paths through the element plant: the spring-damper law
    # given as a general LTI law is stable just below K_max and unstable just above.
    dev = make_device(
        td=1e-3, mode_f_hz=120.0, mode_zeta=0.02, mode_mass_ratio=0.4, amp_bw_hz=500.0
    )
    B, f0, n = 2.0, 80.0, 2
    k_max = uncoupled_k_max(dev, B, f0, n)
    for K, stable in ((0.99 * k_max, True), (1.01 * k_max, False)):
        q = spring_damper_q(K, B, f0, n, 1, dev.T)
        res = law_stability(dev, lti_q(q.num, q.den, dev.T))
        assert res.stable is stable
        assert res.spectral_radius == pytest.approx(
            uncoupled_stability(dev, K, B, f0, n).spectral_radius, rel=1e-9
        )


def test_degree_limit_counts_the_plant_elements(make_device):
    # 94 samples of delay with n = 2: degree 98 for the rigid plant (accepted; the
    # boundary is the delay's b/(T/2 + td) to 1 %), 101 with a mode and an amplifier
    # lag (plant order 5), refused with the reason.
    kw = dict(T=1e-4, td=94e-4)
    assert uncoupled_k_max(make_device(**kw), 0.0, 50.0, 2) == pytest.approx(
        0.5 / (0.5e-4 + 94e-4), rel=1e-2
    )
    dev = make_device(**kw, mode_f_hz=80.0, mode_zeta=0.05, mode_mass_ratio=0.3, amp_bw_hz=300.0)
    with pytest.raises(BoundaryPrecisionError, match=r"degree 101 .*plant order 5\)"):
        uncoupled_k_max(dev, 0.0, 50.0, 2)


def test_a_delay_that_double_precision_cannot_resolve_is_refused(make_device):
    # 105 samples (degree 109): the 105-fold delay root at z = 0 scatters past the unit
    # circle in double precision and the loop would be called unstable at every K
    # (the mpmath crossing: K_max = 47.56 N/m); the analysis refuses instead of answering.
    with pytest.raises(BoundaryPrecisionError, match="degree 109"):
        uncoupled_k_max(make_device(T=1e-4, td=105e-4), 0.0, 50.0, 2)
