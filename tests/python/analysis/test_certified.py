"""The facts behind the certified search's upper bounds, checked against the exact
per-point analysis at random points of random boxes, and the search's certificate."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hapticrig.analysis import certified as C
from hapticrig.analysis import parse_region, region_sets, stable_k_intervals, uncoupled_k_max
from hapticrig.analysis.passivity import passivity_k_interval
from hapticrig.analysis.regions import sup
from hapticrig.analysis.transfer_function import _negbin_max


def _boxes(rng, count, B_hi=20.0, f_lo=1.0, f_hi=500.0, rel=0.05):
    """Random small boxes (B_lo, B_hi, f_lo, f_hi) inside the default search box."""
    Bc = rng.uniform(0.0, B_hi, count)
    hB = rng.uniform(0.001, rel, count) * B_hi
    fc = np.exp(rng.uniform(math.log(f_lo), math.log(f_hi), count))
    rf = 1.0 + rng.uniform(0.001, rel, count)
    return np.maximum(Bc - hB, 0.0), Bc + hB, np.maximum(fc / rf, f_lo), np.minimum(fc * rf, f_hi)


def _inside(rng, box, i, count=6):
    Blo, Bhi, flo, fhi = (x[i] for x in box)
    return rng.uniform(Blo, Bhi, count), np.exp(rng.uniform(math.log(flo), math.log(fhi), count))


@pytest.mark.parametrize("n", [1, 2, 4])
def test_hmax_lower_bound_from_log_concavity(n):
    # max_j (1-a)^n C(j+n-1, n-1) a^j >= max_j min(h_j(a_lo), h_j(a_hi)) on [a_lo, a_hi].
    rng = np.random.default_rng(n)
    a_lo = rng.uniform(0.0, 0.999, 200)
    a_hi = np.minimum(a_lo + rng.uniform(0, 0.05, 200), 0.9995)
    low = C._hmax_lower(n, a_lo, a_hi)
    for lo, hi, lb in zip(a_lo, a_hi, low, strict=True):
        for a in np.linspace(lo, hi, 5):
            assert _negbin_max(n, a, 1 - a) >= lb * (1 - 1e-12)
    # and it is tight on a point interval
    assert C._hmax_lower(n, np.array([0.9]), np.array([0.9]))[0] == pytest.approx(
        _negbin_max(n, 0.9, 0.1), rel=1e-12
    )


def test_quantization_and_passivity_bounds_hold_inside_boxes(example):
    # The (44)/(52) upper ends and the passive range's upper end at random points of a
    # box never exceed the box's bound (facts 1 and 2).
    dev = C._Dev(example)
    rng = np.random.default_rng(2)
    box = _boxes(rng, 8)
    for n in (1, 3):
        alo, ahi = C._a(box[3], dev.T), C._a(box[2], dev.T)
        q1 = C._quant_upper(dev, 1, "table1", n, box[0], alo, ahi)
        q2 = C._quant_upper(dev, 2, "table1", n, box[0], alo, ahi)
        pu = C._passive_upper(dev, n, box[0], box[1], alo, ahi, np.zeros((8, 1)))
        for i in range(8):
            for B, f0 in zip(*_inside(rng, box, i), strict=True):
                sets = region_sets(example, B, f0, n, convention="table1")
                assert sup(sets.q1) <= max(q1[i], 0.0) * (1 + 1e-9) + 1e-9
                assert sup(sets.q_malicious_free) <= max(q2[i], 0.0) * (1 + 1e-9) + 1e-9
                hi = passivity_k_interval(example, B, f0, n)[1]
                assert not hi > pu[i] * (1 + 1e-9)


def test_stability_bound_holds_inside_boxes_and_is_tight_when_small(example, phantom):
    # Fact 3: the crossing-bracket bound is above the exact uncoupled K_max at every
    # sampled point of the box, and within 1 % of it for a box of 1e-4 relative size.
    rng = np.random.default_rng(3)
    for model in (example, phantom):
        dev = C._Dev(model)
        box = _boxes(rng, 10)
        for n in (1, 2, 4):
            Bc, fc = 0.5 * (box[0] + box[1]), np.sqrt(box[2] * box[3])
            _lb, ks, theta, _p = C._centre_values(dev, "B1", n, Bc, fc)
            alo, ahi = C._a(box[3], dev.T), C._a(box[2], dev.T)
            ub = C._stab_upper(dev, n, box[0], box[1], alo, ahi, theta)
            for i in range(10):
                for B, f0 in zip(*_inside(rng, box, i), strict=True):
                    assert uncoupled_k_max(model, B, f0, n) <= ub[i] * (1 + 1e-9)
    dev = C._Dev(example)
    B, f0 = np.array([5.263]), np.array([50.0])
    _lb, ks, theta, _p = C._centre_values(dev, "B1", 3, B, f0)
    ub = C._stab_upper(
        dev,
        3,
        B * (1 - 1e-4),
        B * (1 + 1e-4),
        *C._a(f0 * [1 + 1e-4, 1 - 1e-4], dev.T)[:, None],
        theta,
    )  # noqa: E501
    assert ks[0] <= ub[0] <= ks[0] * 1.01


def test_unstable_box_certificate(example):
    # Large damping behind a 1 Hz filter is unstable from K = 0+; the arcs give a
    # level L with no crossing K in (L, U] anywhere in the box, so with the centre
    # unstable at (L + U)/2 every point is unstable there: indeed K_max <= L at
    # random points of the box.
    dev = C._Dev(example)
    box = (np.array([10.0]), np.array([10.01]), np.array([1.0]), np.array([1.01]))
    U = 1100.0
    L = C._crossing_free_above(dev, 3, 10.0, 10.01, *C._a([1.01, 1.0], dev.T), U)
    assert L < U and C._unstable_at(dev, 3, 10.005, 1.005, 0.5 * (L + U))
    rng = np.random.default_rng(4)
    for B, f0 in zip(*_inside(rng, box, 0), strict=True):
        assert uncoupled_k_max(example, B, f0, 3) <= L
    # a box around the B1 optimum has crossings near K_max ~ 1062 < U: not certified
    assert C._crossing_free_above(dev, 3, 5.2, 5.3, *C._a([51.0, 49.0], dev.T), U) == math.inf


def test_box_certificate_sits_above_stable_islands(example):
    # n = 3 behind a ~1.2 Hz filter with B ~ 3 Ns/m: unstable at 0+ but stable again
    # on islands of K ~ 30-130 N/m (low-frequency crossings at theta ~ 0.01). The
    # level L must lie above every island of the box (not at 2 K_max of the centre);
    # then K_max <= L holds at every point, islands included.
    dev = C._Dev(example)
    box = (np.array([3.0]), np.array([3.05]), np.array([1.30]), np.array([1.32]))
    U = 1104.0
    L = C._crossing_free_above(dev, 3, 3.0, 3.05, *C._a([1.32, 1.30], dev.T), U)
    assert L < U and C._unstable_at(dev, 3, 3.025, 1.31, 0.5 * (L + U))
    rng = np.random.default_rng(6)
    for B, f0 in zip(*_inside(rng, box, 0), strict=True):
        iv = stable_k_intervals(example, B, f0, 3)
        assert all(hi <= L for _lo, hi in iv)


def test_compiled_crossing_levels_equal_the_python_reference(example):
    # _core.crossing_free_levels is the compiled twin of _crossing_free_above: the
    # same level (to rounding) or the same refusal (inf) on random boxes and orders.
    dev = C._Dev(example)
    rng = np.random.default_rng(7)
    for n in (1, 2, 3, 4):
        Blo = rng.uniform(0.0, 19.0, 12)
        Bhi = Blo + rng.uniform(0.01, 1.0, 12)
        flo = np.exp(rng.uniform(0.0, 6.0, 12))
        fhi = flo * np.exp(rng.uniform(0.01, 0.3, 12))
        alo, ahi = C._a(fhi, dev.T), C._a(flo, dev.T)
        for U in (300.0, 1100.0):
            boxes = zip(Blo, Bhi, alo, ahi, strict=True)
            ref = np.array([C._crossing_free_above(dev, n, *x, U) for x in boxes])
            got = C._crossing_levels(dev, n, Blo, Bhi, alo, ahi, U)
            assert np.array_equal(np.isinf(got), np.isinf(ref)), (n, U)
            fin = np.isfinite(ref)
            assert got[fin] == pytest.approx(ref[fin], rel=1e-12), (n, U)


def test_certified_search_bounds_every_sampled_configuration(example):
    # The proven upper bound of A1 is above the exact A1 supremum at random (B, f0, n)
    # of the box, and the best point is inside A1 and above the paper grid's 142.86.
    res = C.certified_optimum(example, "A1", (1, 2), (0.0, 2.0), (100.0, 500.0), rel_tol=1e-2)
    assert res.certified_gap >= 0 and res.upper_bound >= res.K
    assert res.certified_gap <= 1.5e-2
    assert res.K > 1.1 * 142.86
    rng = np.random.default_rng(5)
    stab, quant, conv = parse_region("A1")
    for _ in range(25):
        B, f0, n = rng.uniform(0, 2.0), rng.uniform(100.0, 500.0), int(rng.integers(1, 3))
        k = sup(region_sets(example, B, f0, n, convention=conv).region(stab, quant))
        assert k <= res.upper_bound * (1 + 1e-9)


def test_certified_search_refuses_what_it_cannot_bound(example):
    with pytest.raises(ValueError, match="covers the A and B regions"):
        C.certified_optimum(example, "C4", (1,), (0.0, 1.0), (1.0, 10.0))
    with pytest.raises(ValueError, match=r"needs 0 <= B_lo < B_hi.*B_range=\(-1.0, 1.0\)"):
        C.certified_optimum(example, "A1", (1,), (-1.0, 1.0), (1.0, 10.0))


def test_compiled_box_bounds_equal_the_python_references(example):
    # _core.stability_upper_bounds and _core.passive_k_highs are the compiled twins of
    # _stab_upper_py and _passive_hi_many_py: the same uncoupled K_max bound over random
    # boxes (never below the centre's exact K_max) and the same passive top to rounding.
    dev = C._Dev(example)
    rng = np.random.default_rng(8)
    for n in (1, 2, 4):
        Blo, Bhi, flo, fhi = _boxes(rng, 40)
        Bc, fc = 0.5 * (Blo + Bhi), np.sqrt(flo * fhi)
        _lb, ks, theta, _p = C._centre_values(dev, "B1", n, Bc, fc)
        alo, ahi = C._a(fhi, dev.T), C._a(flo, dev.T)
        got = C._stab_upper(dev, n, Blo, Bhi, alo, ahi, theta)
        ref = C._stab_upper_py(dev, n, Blo, Bhi, alo, ahi, theta)
        assert np.array_equal(np.isinf(got), np.isinf(ref))
        fin = np.isfinite(ref)
        assert got[fin] == pytest.approx(ref[fin], rel=1e-12)
        assert np.all(got >= ks * (1 - 1e-9))
        val, _arg = C._passive_hi_many(dev, Bc, C._a(fc, dev.T), n)
        rval, _rarg = C._passive_hi_many_py(dev, Bc, C._a(fc, dev.T), n)
        assert val == pytest.approx(rval, rel=1e-10)


# -- plant elements (issue 14) ------------------------------------------------------------
ELEMENTS = {
    "mode 80 Hz, zeta 0.05": dict(mode_f_hz=80.0, mode_zeta=0.05, mode_mass_ratio=0.3),
    "amplifier lag 300 Hz": dict(amp_bw_hz=300.0),
    "mode 450 Hz, zeta 0.01 + lag 800 Hz": dict(
        mode_f_hz=450.0, mode_zeta=0.01, mode_mass_ratio=0.3, amp_bw_hz=800.0
    ),
}
EXAMPLE_KW = dict(m=0.25, b=0.5, c=0.1, delta=5e-5, T=1e-3, td=3e-3)


@pytest.mark.parametrize("name", list(ELEMENTS))
def test_factored_arc_bounds_hold_on_the_arc(name, make_device):
    # |A| = |z^k / G| and |dA/dtheta| at sampled theta of an arc never exceed the bounds
    # built from the distances of the arc to G's poles and zeros (the mode's lightly
    # damped poles and anti-resonance zeros included).
    dev = C._Dev(make_device(**EXAMPLE_KW, **ELEMENTS[name]))
    assert not dev.rigid
    rng = np.random.default_rng(11)
    tc = np.exp(rng.uniform(math.log(1e-4), math.log(3.1), 60))
    dth = tc * rng.uniform(1e-4, 0.2, 60)
    A_s, dA_s = C._factored_arc_A(dev, np.exp(1j * tc) - 1.0, dth)
    for t, d, a_s, da_s in zip(tc, dth, A_s, dA_s, strict=True):
        th = t + d * np.linspace(-1.0, 1.0, 21)
        h = 1e-7 * t
        deriv = (dev.A(th + h) - dev.A(th - h)) / (2 * h)
        if np.isfinite(a_s):
            assert np.all(np.abs(dev.A(th)) <= a_s * (1 + 1e-9))
            assert np.all(np.abs(deriv) <= da_s * (1 + 1e-6))


@pytest.mark.parametrize("name", list(ELEMENTS))
def test_box_bounds_hold_inside_boxes_with_plant_elements(name, make_device):
    # Facts 1-3 with a mode or an amplifier lag: the lag-attenuated (52) upper end, the
    # passive top and the crossing-bracket K_max bound are above the exact per-point
    # values at random points of random boxes.
    model = make_device(**EXAMPLE_KW, **ELEMENTS[name])
    dev = C._Dev(model)
    rng = np.random.default_rng(12)
    box = _boxes(rng, 6)
    alo, ahi = C._a(box[3], dev.T), C._a(box[2], dev.T)
    for n in (1, 3):
        Bc, fc = 0.5 * (box[0] + box[1]), np.sqrt(box[2] * box[3])
        _lb, ks, theta, _p = C._centre_values(dev, "B1", n, Bc, fc)
        ub = C._stab_upper(dev, n, box[0], box[1], alo, ahi, theta)
        assert np.all(ub >= ks * (1 - 1e-9))
        q2 = C._quant_upper(dev, 2, "table1", n, box[0], alo, ahi)
        pu = C._passive_upper(dev, n, box[0], box[1], alo, ahi, np.zeros((6, 1)))
        for i in range(6):
            for B, f0 in zip(*_inside(rng, box, i, count=3), strict=True):
                assert uncoupled_k_max(model, B, f0, n) <= ub[i] * (1 + 1e-9)
                sets = region_sets(model, B, f0, n, convention="table1")
                assert sup(sets.q_malicious_free) <= max(q2[i], 0.0) * (1 + 1e-9) + 1e-9
                assert not passivity_k_interval(model, B, f0, n)[1] > pu[i] * (1 + 1e-9)


@pytest.mark.parametrize("name", list(ELEMENTS))
def test_compiled_box_bounds_take_the_factored_plant(name, make_device):
    # With elements the compiled fact-3 kernels get G(z) as gain, zeros and poles and
    # give the Python references' bounds and levels (to rounding, the same refusals).
    dev = C._Dev(make_device(**EXAMPLE_KW, **ELEMENTS[name]))
    rng = np.random.default_rng(9)
    for n in (1, 3):
        Blo, Bhi, flo, fhi = _boxes(rng, 30)
        Bc, fc = 0.5 * (Blo + Bhi), np.sqrt(flo * fhi)
        _lb, ks, theta, _p = C._centre_values(dev, "B1", n, Bc, fc)
        alo, ahi = C._a(fhi, dev.T), C._a(flo, dev.T)
        got = C._stab_upper(dev, n, Blo, Bhi, alo, ahi, theta)
        ref = C._stab_upper_py(dev, n, Blo, Bhi, alo, ahi, theta)
        assert np.array_equal(np.isinf(got), np.isinf(ref))
        assert got[np.isfinite(ref)] == pytest.approx(ref[np.isfinite(ref)], rel=1e-12)
        assert np.all(got >= ks * (1 - 1e-9))
        U = 1100.0
        lev = C._crossing_levels(dev, n, Blo[:8], Bhi[:8], alo[:8], ahi[:8], U)
        boxes = zip(Blo[:8], Bhi[:8], alo[:8], ahi[:8], strict=True)
        lref = np.array([C._crossing_free_above(dev, n, *x, U) for x in boxes])
        assert np.array_equal(np.isinf(lev), np.isinf(lref))
        assert lev[np.isfinite(lref)] == pytest.approx(lref[np.isfinite(lref)], rel=1e-12)


def test_compiled_box_bounds_refuse_a_malformed_factored_plant():
    from hapticrig.analysis.batch import _kernel

    kern = _kernel()
    if kern is None:
        pytest.skip("this _core has no batch kernel")
    one = np.array([1.0])
    with pytest.raises(ValueError, match=r"one zero fewer than poles, got gain 1e-06 m/N, 2 zero"):
        kern.crossing_free_levels(
            1e-3, 0.0, 0.0, 0.0, 0.0, 1, 1, one, one, 0.5 * one, 0.6 * one, 10.0, [0.1, 1.0],
            gain=1e-6, zero_offsets=[-1.0, -0.5], pole_offsets=[0.0, -0.1],
        )  # fmt: skip
