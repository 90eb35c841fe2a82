"""Double precision against an mpmath reference at the extremes.

The reference (mp_reference.py) derives G(z) from partial fractions, solves the
crossing Im F(theta) = 0 at 40 digits and checks, with polynomial roots in z, that
the loop is stable just below the boundary and unstable just above it.
"""

from __future__ import annotations

import warnings

import pytest
from mp_reference import MpLoop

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
