"""Quantization error (Eqs. 25-27, 44-53)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hapticrig.analysis import (
    baf_attenuation,
    describing_function,
    malicious_k_max,
    no_malicious_limit_cycles,
    predict_limit_cycle,
    quantization_error_passive,
    quantization_passive_k_max,
    spring_damper_q,
    uncoupled_lc_k_max,
    uncoupled_stability,
)
from hapticrig.analysis.regions import classify


def test_describing_function_limits():
    # Eq. (25): 2/(pi A) below one interval, minimum 2/pi at A = 1, -> 1 for large A.
    assert describing_function(0.25) == pytest.approx(2 / (math.pi * 0.25))
    assert describing_function(1.0) == pytest.approx(2 / math.pi)
    assert describing_function(400.0) == pytest.approx(1.0, abs=2e-3)
    with pytest.raises(ValueError, match="amplitude A must be positive"):
        describing_function(-1.0)


def test_limit_cycle_prediction_solves_eq26(example):
    pred = predict_limit_cycle(example, 600.0, 5.26, 50.0, 3)
    gm = uncoupled_stability(example, 600.0, 5.26, 50.0, 3).gain_margin
    assert pred.exists and pred.gain_margin == pytest.approx(gm)
    # On the limit cycle N(A) = GM, i.e. L N = -1 at the phase crossover w*.
    assert describing_function(pred.amplitude_intervals) == pytest.approx(gm, rel=1e-12)
    assert pred.amplitude_m == pytest.approx(pred.amplitude_intervals * example.delta)
    for a in pred.all_amplitudes:
        assert describing_function(a) == pytest.approx(gm, rel=1e-9)


def test_no_limit_cycle_prediction_for_an_unstable_loop(example):
    assert predict_limit_cycle(example, 5000.0, 5.26, 50.0, 3).exists is False


def test_pure_spring_conditions_reduce_to_abbott_okamura(example):
    # B = 0: ||Q||_l1 = |Q(-1)| = K, so (44) is K < c/Delta and (52) K < 2c/Delta
    # (Abbott & Okamura: limit cycles possible when K Delta/2 > c).
    c, d = example.c, example.delta
    assert quantization_passive_k_max(example, 0.0, None, 0) == pytest.approx(c / d)
    assert malicious_k_max(example, 0.0, None, 0) == pytest.approx(2 * c / d)
    assert uncoupled_lc_k_max(example, 0.0, None, 0) == pytest.approx(
        2 * (c + example.b * d / example.T) / d
    )


def test_eq52_as_printed_is_vacuous_for_odd_delay(example):
    # k = 3: Q(-1) < 0, so c > Q(-1) Delta/2 holds for every K.
    assert malicious_k_max(example, 5.0, 50.0, 2, convention="printed") == math.inf
    q = spring_damper_q(1e6, 5.0, 50.0, 2, 3, example.T)
    assert no_malicious_limit_cycles(example, q, convention="printed")
    assert not no_malicious_limit_cycles(example, q, convention="abs")


def test_conventions_differ_by_the_factor_two_in_delta(example):
    B, f0, n = 14.74, 80.0, 4
    q = spring_damper_q(0.0, B, f0, n, 3, example.T)
    damp = B * q.damper_baf()
    assert malicious_k_max(example, B, f0, n, "abs") == pytest.approx(2 * 2000.0 - damp)
    assert malicious_k_max(example, B, f0, n, "table1") == pytest.approx(2000.0 - damp)


def test_onsets_are_consistent_with_the_inequalities(example):
    B, f0, n = 3.0, 60.0, 2
    for fn, check in ((quantization_passive_k_max, quantization_error_passive),):
        k = fn(example, B, f0, n)
        below = spring_damper_q(k * (1 - 1e-9), B, f0, n, 3, example.T)
        above = spring_damper_q(k * (1 + 1e-9), B, f0, n, 3, example.T)
        assert check(example, below) and not check(example, above)
    k = malicious_k_max(example, B, f0, n)
    assert no_malicious_limit_cycles(example, spring_damper_q(k * (1 - 1e-9), B, f0, n, 3, 1e-3))
    assert not no_malicious_limit_cycles(
        example, spring_damper_q(k * (1 + 1e-9), B, f0, n, 3, 1e-3)
    )


def test_more_filtering_expands_the_quantization_passive_region(example):
    # Fig. 17: lower cut-off or higher order -> larger quantization-error passive K.
    k = [quantization_passive_k_max(example, 2.0, f0, 1) for f0 in (200.0, 50.0, 10.0)]
    assert k[0] < k[1] < k[2]
    assert quantization_passive_k_max(example, 2.0, 50.0, 1) < quantization_passive_k_max(
        example, 2.0, 50.0, 3
    )


def test_zero_quantization_means_no_quantization_limit(make_device):
    dev = make_device(delta=0.0)
    assert quantization_passive_k_max(dev, 1.0, 50.0, 1) == math.inf
    assert malicious_k_max(dev, 1.0, 50.0, 1) == math.inf
    assert np.isinf(uncoupled_lc_k_max(dev, 1.0, 50.0, 1))


def test_amplifier_lag_attenuates_the_back_and_forth_force_by_tanh(make_device):
    # The back-and-forth force alternates every sample; held, it is a +/-1 square wave.
    # Through the lag w_a/(s + w_a) (exact per-sample recursion) its steady swing at the
    # sample instants is +/- tanh(w_a T/2), the factor (52)/(53) apply to |Q|_BAF.
    T, f_a = 1e-3, 300.0
    dev = make_device(T=T, amp_bw_hz=f_a)
    decay = math.exp(-2 * math.pi * f_a * T)
    y = 0.0
    for k in range(400):
        u = 1.0 if k % 2 == 0 else -1.0
        y = u + (y - u) * decay
    assert baf_attenuation(dev) == pytest.approx(abs(y), rel=1e-12)
    assert baf_attenuation(make_device(T=T)) == 1.0


def test_limit_cycle_onsets_with_an_amplifier_lag(make_device):
    # |K + B D(-1) H(-1)^n| tanh(pi f_a T) < budget / (frac Delta): the onsets grow by
    # 1/tanh on the K + damper part, and classify agrees on both sides of them.
    B, f0, n = 2.0, 60.0, 2
    rigid, lag = make_device(td=1e-3), make_device(td=1e-3, amp_bw_hz=200.0)
    att = baf_attenuation(lag)
    assert 0.0 < att < 1.0
    damp = B * spring_damper_q(0.0, B, f0, n, 1, 1e-3).damper_baf()
    for onset in (malicious_k_max, uncoupled_lc_k_max):
        assert onset(lag, B, f0, n) + damp == pytest.approx((onset(rigid, B, f0, n) + damp) / att)
    k = malicious_k_max(lag, B, f0, n)
    assert no_malicious_limit_cycles(lag, spring_damper_q(k * (1 - 1e-9), B, f0, n, 1, 1e-3))
    assert not no_malicious_limit_cycles(lag, spring_damper_q(k * (1 + 1e-9), B, f0, n, 1, 1e-3))
    k = uncoupled_lc_k_max(lag, B, f0, n)
    assert classify(lag, k * (1 - 1e-9), B, f0, n).no_uncoupled_limit_cycles
    assert not classify(lag, k * (1 + 1e-9), B, f0, n).no_uncoupled_limit_cycles
