"""The vectorized classifier against the per-configuration reference path."""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
import pytest

import hapticrig as hr
from hapticrig.analysis import BoundaryPrecisionError, batch, classify
from hapticrig.analysis.batch import ClassificationArrays, classify_many, plant_factors
from hapticrig.analysis.plant import zoh_plant

BOOLS = (
    "sampled_data_passive",
    "uncoupled_stable",
    "quantization_error_passive",
    "no_malicious_limit_cycles",
    "no_uncoupled_limit_cycles",
    "stability_region",
    "quantization_region",
)
VALUES = (
    "gain_margin",
    "l1_norm",
    "baf_sum",
    "w_star",
    "k_max_uncoupled",
    "passivity_required_damping",
)

DEVICES = {
    "example (T = 1 ms, 3 samples)": dict(m=0.25, b=0.5, c=0.1, delta=5e-5, T=1e-3, td=3e-3),
    "phantom (no delay)": dict(m=0.094, b=0.1, c=0.11, delta=5.25e-5, T=1e-3, td=0.0),
    "fast (T = 100 us, 5 samples)": dict(m=0.1, b=0.2, c=0.05, delta=1e-5, T=1e-4, td=5e-4),
    "light, slow (T = 2 ms, 1 sample)": dict(m=0.02, b=0.05, c=0.02, delta=2e-5, T=2e-3, td=2e-3),
}


def _random_set(dev, rng, size):
    """Configurations spread over the stable and unstable parts of each device."""
    n = rng.integers(0, 5, size)
    nyq = 0.5 / dev.T
    f0 = np.where(n > 0, np.exp(rng.uniform(np.log(1.0), np.log(0.99 * nyq), size)), np.nan)
    B = rng.uniform(-0.5, 20.0, size) * (dev.T / 1e-3)
    K = np.exp(rng.uniform(np.log(1.0), np.log(2e4 * 1e-3 / dev.T), size))
    return K, B, f0, n


def _assert_row_equal(arr: ClassificationArrays, i: int, ref, where: str) -> None:
    for key in BOOLS:
        assert getattr(arr, key)[i] == getattr(ref, key), f"{where}: {key}"
    for key in VALUES:
        a, r = float(getattr(arr, key)[i]), float(getattr(ref, key))
        if math.isfinite(r):
            assert a == pytest.approx(r, rel=1e-9, abs=1e-300), f"{where}: {key}"
        else:
            assert math.isnan(r) == math.isnan(a) and (math.isnan(r) or a == r), f"{where}: {key}"


@pytest.fixture(params=["kernel", "numpy"])
def batch_path(request, monkeypatch):
    """Run a test on the compiled kernel (_core) and on the numpy batch."""
    if request.param == "kernel" and batch._kernel() is None:
        pytest.skip("this _core has no batch kernel")
    monkeypatch.setattr(batch, "USE_KERNEL", request.param == "kernel")
    return request.param


@pytest.mark.parametrize("name", list(DEVICES))
def test_batch_equals_the_per_configuration_path_on_random_sets(name, batch_path):
    # Booleans and regions bit-identical, every value to 1e-9 relative, on random
    # (K, B, f0, n) with f0 from 1 Hz to Nyquist, B slightly negative to large; the
    # batch answers almost every row itself (few hand-offs to the reference path).
    dev = hr.DeviceModel(name="t", **DEVICES[name])
    rng = np.random.default_rng(16)
    K, B, f0, n = _random_set(dev, rng, 50)
    arr = classify_many(dev, K, B, f0, n)
    assert len(arr) == 50
    assert np.count_nonzero(arr.fallback) <= 5
    for i in range(K.size):
        fi = None if n[i] == 0 else float(f0[i])
        ref = classify(dev, float(K[i]), float(B[i]), fi, int(n[i]))
        _assert_row_equal(arr, i, ref, f"{name} row {i}")


def test_classify_on_arrays_dispatches_to_the_batch(example):
    res = classify(
        example, np.array([100.0, 1000.0, 1800.0]), [0.0, 5.26, 14.74], [None, 50, 80], [0, 3, 4]
    )
    assert isinstance(res, ClassificationArrays)
    # The three known points of the region tests: A1, B1, B2 neighbourhoods.
    assert list(res.stability_region) == ["A", "B", "B"]
    assert list(res.quantization_region) == [1, 1, 2]
    assert res.row(0)["gain_margin"] is None or res.row(0)["gain_margin"] > 1


def test_batch_rows_at_the_mpmath_extremes_match_or_are_refused(make_device, batch_path):
    # The double-precision extremes of test_extremes.py: each row equals the
    # per-configuration answer (computed by the batch or handed to that path).
    from test_extremes import CASES

    for name, c in CASES.items():
        dev = make_device(m=c["m"], b=c["b"], T=c["T"], td=c["k"] * c["T"], delta=1e-5)
        K = np.array([0.5, 0.999]) * classify(dev, 1.0, c["B"], c["f0"], c["n"]).k_max_uncoupled
        arr = classify_many(dev, K, c["B"], c["f0"], c["n"])
        for i, Ki in enumerate(K):
            _assert_row_equal(arr, i, classify(dev, float(Ki), c["B"], c["f0"], c["n"]), name)


def test_unrepresentable_rows_are_refused_naming_the_row(make_device):
    # 1000 samples of delay: the per-configuration path refuses, so the batch does too.
    dev = make_device(m=0.25, b=0.5, T=1e-6, td=1000e-6)
    with pytest.raises(BoundaryPrecisionError, match=r"row 0: .*double-precision root finding"):
        classify_many(dev, [1.0, 2.0], [5.0, 5.0], [50.0, 50.0], [0, 4])


def test_bad_rows_are_named(example):
    with pytest.raises(ValueError, match=r"row 2: virtual stiffness K must be a finite number"):
        classify_many(example, [1.0, 2.0, math.nan], 0.0, None, 0)
    with pytest.raises(ValueError, match=r"row 1: cut-off frequency f0 is required for filter"):
        classify_many(example, [1.0, 2.0], 1.0, [50.0, math.nan], [1, 2])
    with pytest.raises(ValueError, match=r"row 0: filter order n must be an integer >= 0"):
        classify_many(example, [1.0], 1.0, [50.0], [1.5])
    with pytest.raises(ValueError, match=r"sweep.csv: row 7: cut-off frequency f0 must be pos"):
        classify_many(example, [1.0], 1.0, [-5.0], [1], labels=["sweep.csv: row 7"])
    with pytest.raises(ValueError, match=r"must have one shape or broadcast"):
        classify_many(example, [1.0, 2.0], [1.0, 2.0, 3.0], None, 0)


class _FactoredPlant(NamedTuple):
    """A plant given as gain, zero and pole offsets (the generalized DiscretePlant form)."""

    gain: float
    zero_offsets: np.ndarray
    pole_offsets: np.ndarray


def test_kernel_takes_a_plant_as_gain_zeros_and_poles(example):
    # The rigid ZOH plant read as (b1, [zero], [poles]) and the same plant given in the
    # generalized form with a cancelling pole-zero pair at z = 0.5 (one more fixed,
    # stable pole) give the same uncoupled boundary, row by row.
    kern = batch._kernel()
    if kern is None:
        pytest.skip("this _core has no batch kernel")
    T, k = example.T, example.delay_samples()
    p = zoh_plant(example.m, example.b, T)
    gain, zeros, poles = plant_factors(p)
    assert gain == p.b1 and zeros == [complex(p.zero_offset)] and len(poles) == 2
    q = _FactoredPlant(gain, np.array([*zeros, -0.5]), np.array([*poles, -0.5]))
    B = np.array([0.5, 5.26, 14.7])
    oma = -np.expm1(-2 * math.pi * np.array([200.0, 50.0, 80.0]) * T)
    a = kern.uncoupled_boundaries(T, *plant_factors(p), k, 3, B, oma)
    b = kern.uncoupled_boundaries(T, *plant_factors(q), k, 3, B, oma)
    assert a[5].all() and b[5].all()
    assert b[0] == pytest.approx(a[0], rel=1e-9) and b[1] == pytest.approx(a[1], rel=1e-9)
    # not strictly proper: the kernel cannot take it, the batch uses the reference path
    assert plant_factors(_FactoredPlant(1.0, np.array([0.1]), np.array([0.2]))) is None


def test_kernel_refuses_bad_arrays_naming_them():
    kern = batch._kernel()
    if kern is None:
        pytest.skip("this _core has no batch kernel")
    with pytest.raises(ValueError, match=r"one_minus_a has 1 rows, expected 2"):
        kern.uncoupled_boundaries(1e-3, 1e-6, [-2.0], [0.0, -0.002], 3, 1, [1.0, 2.0], [0.5])
    with pytest.raises(ValueError, match=r"delay k must be >= 0 samples, got -2"):
        kern.uncoupled_boundaries(1e-3, 1e-6, [-2.0], [0.0, -0.002], -2, 1, [1.0], [0.5])


# -- plant elements (issue 14): the batch builds G(z) from the model's elements -----------
ELEMENT_DEVICES = {
    "mode 80 Hz, zeta 0.05": dict(mode_f_hz=80.0, mode_zeta=0.05, mode_mass_ratio=0.3),
    "amplifier lag 300 Hz": dict(amp_bw_hz=300.0),
    "mode 450 Hz zeta 0.01 + lag 800 Hz": dict(
        mode_f_hz=450.0, mode_zeta=0.01, mode_mass_ratio=0.3, amp_bw_hz=800.0
    ),
}


@pytest.mark.parametrize("name", list(ELEMENT_DEVICES))
def test_batch_equals_the_per_configuration_path_with_plant_elements(name, batch_path):
    # With a structural mode (plant order 4), an amplifier lag (order 3) or both (order
    # 5) the batch uses the same G(z) as the reference (one factor per plant zero and
    # pole): booleans and regions bit-identical, values to 1e-9 relative, and the
    # (52)/(53) decisions use |Q|_BAF attenuated by the lag, as regions.classify does.
    dev = hr.DeviceModel(
        name="t", **DEVICES["example (T = 1 ms, 3 samples)"], **ELEMENT_DEVICES[name]
    )
    rng = np.random.default_rng(14)
    K, B, f0, n = _random_set(dev, rng, 30)
    arr = classify_many(dev, K, B, f0, n)
    assert np.count_nonzero(arr.fallback) <= 5
    for i in range(K.size):
        fi = None if n[i] == 0 else float(f0[i])
        ref = classify(dev, float(K[i]), float(B[i]), fi, int(n[i]))
        _assert_row_equal(arr, i, ref, f"{name} row {i}")
        assert arr.row(i)["plant_notes"] == list(ref.plant_notes)
    assert arr.plant_notes and all(": " in note for note in arr.plant_notes)


def test_uncoupled_k_max_many_sees_the_amplifier_lag(make_device, batch_path):
    # A 300 Hz amplifier lag adds phase lag at the crossover, so the uncoupled boundary
    # falls below the rigid device's; the batch gives the per-configuration value, not
    # the rigid one.
    from hapticrig.analysis import uncoupled_k_max
    from hapticrig.analysis.batch import uncoupled_k_max_many

    kw = dict(m=0.25, b=0.5, c=0.1, delta=5e-5, T=1e-3, td=3e-3)
    lag = make_device(**kw, amp_bw_hz=300.0)
    B, f0 = np.array([0.1, 2.0, 8.0]), np.array([20.0, 60.0, 150.0])
    km, _w = uncoupled_k_max_many(lag, B, f0, 1)
    rigid, _w = uncoupled_k_max_many(make_device(**kw), B, f0, 1)
    for i in range(B.size):
        assert km[i] == pytest.approx(uncoupled_k_max(lag, B[i], f0[i], 1), rel=1e-9)
    assert np.all(km < rigid)


def test_batch_rows_at_the_lightly_damped_mode_extremes_match(batch_path):
    # The zeta = 0.01 mode cases of test_extremes.py (near and above Nyquist, T = 10 us
    # with 3 samples and n = 4, with an amplifier lag; each checked there against a
    # 40-digit reference): the batch answers every row itself (no hand-off), each
    # equal to the per-configuration answer.
    from test_extremes import MODE_CASES, _mode_device

    for name, c in MODE_CASES.items():
        dev = _mode_device(c)
        k_max = classify(dev, 1.0, c["B"], c["f0"], c["n"]).k_max_uncoupled
        K = np.array([0.5, 0.999, 1.001]) * (k_max if k_max > 0 else 1.0)
        arr = classify_many(dev, K, c["B"], c["f0"], c["n"])
        assert not arr.fallback.any(), name
        for i, Ki in enumerate(K):
            _assert_row_equal(arr, i, classify(dev, float(Ki), c["B"], c["f0"], c["n"]), name)
