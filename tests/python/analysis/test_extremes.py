"""Double precision against an mpmath reference at the extremes.

The reference (mp_reference.py) derives G(z) from partial fractions, solves the
crossing Im F(theta) = 0 at 40 digits and checks, with polynomial roots in z, that
the loop is stable just below the boundary and unstable just above it.
"""

from __future__ import annotations

import math
import warnings

import pytest
from mp_reference import MpElementsLoop, MpLoop

import hapticrig as hr
from hapticrig.analysis import (
    BoundaryPrecisionError,
    NumericalPrecisionWarning,
    classify,
    spring_damper_q,
    uncoupled_stability,
)

CASES = {
    "T=10us, f0=5kHz, n=4": dict(m=0.25, b=0.5, T=1e-5, k=0, B=5.0, f0=5000.0, n=4),
    "T=10us, f0=5kHz, n=4, 3 samples": dict(m=0.25, b=0.5, T=1e-5, k=3, B=5.0, f0=5000.0, n=4),
    "12-sample delay": dict(m=0.25, b=0.5, T=1e-3, k=12, B=5.0, f0=50.0, n=2),
    "20-sample delay, T=10us": dict(m=0.1, b=0.1, T=1e-5, k=20, B=1.0, f0=5000.0, n=4),
    "m = 1 g": dict(m=0.001, b=0.05, T=1e-3, k=1, B=0.1, f0=100.0, n=2),
    "K_max ~ 3e6 N/m": dict(m=0.25, b=5.0, T=1e-5, k=0, B=10.0, f0=2000.0, n=1),
    "f0 = 1 mHz": dict(m=0.25, b=0.5, T=1e-3, k=3, B=0.05, f0=0.001, n=3),
    "f0 = 499 Hz (Nyquist 500 Hz)": dict(m=0.25, b=0.5, T=1e-3, k=3, B=5.0, f0=499.0, n=4),
}


def _device(c):
    return hr.DeviceModel(m=c["m"], b=c["b"], c=0.1, delta=1e-5, T=c["T"], td=c["k"] * c["T"])


@pytest.mark.parametrize("name", list(CASES))
def test_uncoupled_boundary_matches_mpmath(name):
    c = CASES[name]
    with warnings.catch_warnings():
        warnings.simplefilter("error", NumericalPrecisionWarning)
        res = uncoupled_stability(_device(c), 1.0, c["B"], c["f0"], c["n"])
    ref = MpLoop(c["m"], c["b"], c["T"], c["k"], c["B"], c["f0"], c["n"], dps=40)
    k_ref, theta_ref = ref.crossing(res.w_star * c["T"])
    assert res.k_max == pytest.approx(float(k_ref), rel=1e-10)
    assert res.w_star * c["T"] == pytest.approx(float(theta_ref), rel=1e-8)
    # The reference loop is stable just below and unstable just above: it is the
    # first crossing, not just some crossing.
    assert ref.spectral_radius(k_ref * (1 - 1e-7)) < 1 < ref.spectral_radius(k_ref * (1 + 1e-7))
    assert ref.spectral_radius(k_ref / 2) < 1


def test_stiff_law_quantities_at_1e5(make_device):
    # K = 1e5 N/m on a fast display: l1 norm and Q(-1) against direct mpmath sums.
    import mpmath as mp

    dev = make_device(m=0.25, b=5.0, T=1e-5, td=3e-5, delta=1e-6, c=0.2)
    q = spring_damper_q(1e5, 10.0, 2000.0, 2, 3, 1e-5)
    mp.mp.dps = 40
    a = mp.exp(-2 * mp.pi * 2000 * mp.mpf("1e-5"))
    baf = -(mp.mpf(1e5) + 10 * 2 / mp.mpf("1e-5") * ((1 - a) / (1 + a)) ** 2)
    assert q.baf_sum() == pytest.approx(float(baf), rel=1e-13)
    r = classify(dev, 1e5, 10.0, 2000.0, 2)
    assert r.uncoupled_stable and r.stability_region == "B"
    assert r.l1_norm == pytest.approx(q.l1_norm())


@pytest.mark.parametrize(("k", "f0"), [(1000, 50.0), (400, 0.001)])
def test_unrepresentable_loop_is_refused_not_answered(make_device, k, f0):
    # Hundreds of samples of delay at T = 1 us: the double-precision characteristic
    # polynomial cannot be trusted, and the analysis says so instead of answering.
    dev = make_device(m=0.25, b=0.5, T=1e-6, td=k * 1e-6)
    with pytest.raises(BoundaryPrecisionError, match="double-precision root finding"):
        uncoupled_stability(dev, 1.0, 5.0, f0, 4)


# Lightly damped structural mode (zeta = 0.01) between motor and handle, near and
# above the Nyquist frequency, and with an amplifier lag: the general G(z) of the
# plant elements against a 40-digit state-space reference (MpElementsLoop).
MODE_CASES = {
    "mode 450 Hz (Nyquist 500 Hz), boundary at the mode": dict(
        m=0.25, b=0.5, T=1e-3, k=0, B=20.0, f0=None, n=0, mf=450.0, z=0.01, r=0.6, amp=0.0
    ),
    "mode 250 Hz, boundary at the mode": dict(
        m=0.25, b=0.5, T=1e-3, k=0, B=20.0, f0=None, n=0, mf=250.0, z=0.01, r=0.6, amp=0.0
    ),
    "mode 520 Hz (above Nyquist)": dict(
        m=0.25, b=0.5, T=1e-3, k=1, B=2.0, f0=100.0, n=2, mf=520.0, z=0.01, r=0.3, amp=0.0
    ),
    "mode 1.7 kHz (3.4 x Nyquist)": dict(
        m=0.25, b=0.5, T=1e-3, k=0, B=1.0, f0=50.0, n=1, mf=1700.0, z=0.01, r=0.3, amp=0.0
    ),
    "mode 49 kHz at T=10us, 3 samples, n=4": dict(
        m=0.25, b=0.5, T=1e-5, k=3, B=5.0, f0=5000.0, n=4, mf=49000.0, z=0.01, r=0.3, amp=0.0
    ),
    "mode 80 Hz at T=10us (w T = 5e-3)": dict(
        m=0.25, b=0.5, T=1e-5, k=3, B=5.0, f0=5000.0, n=4, mf=80.0, z=0.01, r=0.3, amp=0.0
    ),
    "mode 480 Hz + amplifier 800 Hz": dict(
        m=0.25, b=0.5, T=1e-3, k=1, B=2.0, f0=100.0, n=2, mf=480.0, z=0.01, r=0.3, amp=800.0
    ),
    "amplifier 300 Hz alone": dict(
        m=0.25, b=0.5, T=1e-3, k=1, B=2.0, f0=100.0, n=2, mf=0.0, z=0.0, r=0.0, amp=300.0
    ),
}


def _mode_device(c):
    return hr.DeviceModel(
        m=c["m"],
        b=c["b"],
        c=0.1,
        delta=1e-5,
        T=c["T"],
        td=c["k"] * c["T"],
        mode_f_hz=c["mf"],
        mode_zeta=c["z"],
        mode_mass_ratio=c["r"],
        amp_bw_hz=c["amp"],
    )


def _mode_reference(c):
    return MpElementsLoop(
        c["m"], c["b"], c["T"], c["k"], c["B"], c["f0"], c["n"], c["mf"], c["z"], c["r"],
        c["amp"], dps=40,
    )  # fmt: skip


@pytest.mark.parametrize("name", list(MODE_CASES))
def test_boundary_with_a_lightly_damped_mode_matches_mpmath(name):
    c = MODE_CASES[name]
    with warnings.catch_warnings():
        warnings.simplefilter("error", NumericalPrecisionWarning)
        res = uncoupled_stability(_mode_device(c), 1.0, c["B"], c["f0"], c["n"])
    ref = _mode_reference(c)
    k_ref, theta_ref = ref.crossing(res.w_star * c["T"])
    assert res.k_max == pytest.approx(float(k_ref), rel=1e-10)
    assert res.w_star * c["T"] == pytest.approx(float(theta_ref), rel=1e-8)
    # first crossing: the 40-digit loop (mode poles within 1e-2 of |z| = 1) is
    # stable just below and at half the boundary, unstable just above
    assert ref.spectral_radius(k_ref * (1 - 1e-7)) < 1 < ref.spectral_radius(k_ref * (1 + 1e-7))
    assert ref.spectral_radius(k_ref / 2) < 1
    if "at the mode" in name:  # the crossing is the mode's, not the rigid loop's
        w_mode = 2 * math.pi * c["mf"]
        assert 0.9 < res.w_star / w_mode < 1.1


def test_damper_that_excites_a_mode_has_no_stable_stiffness():
    # A 120 Hz mode (zeta 0.01, 60 % of the mass on the handle) with B = 20 Ns/m and
    # two samples of delay: the damping law pumps the mode for every K > 0, so the
    # analysis returns K_max = 0, and the 40-digit loop agrees at small and large K.
    c = dict(m=0.25, b=0.5, T=1e-3, k=2, B=20.0, f0=None, n=0, mf=120.0, z=0.01, r=0.6, amp=0.0)
    res = uncoupled_stability(_mode_device(c), 1.0, c["B"], c["f0"], c["n"])
    assert res.k_max == 0.0 and res.intervals == () and not res.stable
    ref = _mode_reference(c)
    for K in (1e-3, 1.0, 100.0, 1e4):
        assert ref.spectral_radius(K) > 1
