"""The control law Q(z) = [K + B D(z) H(z)^n] z^-k (Eqs. 2, 3, 15)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import signal

from hapticrig.analysis import l1_norm, lti_q, spring_damper_q


@pytest.mark.parametrize("n", [0, 1, 2, 4])
@pytest.mark.parametrize("k", [0, 3])
def test_impulse_response_matches_expanded_transfer_function(n, k):
    q = spring_damper_q(K=1500.0, B=7.5, f0=40.0 if n else None, n=n, k=k, T=1e-3)
    h = q.impulse_response(400)
    x = np.zeros(400)
    x[0] = 1.0
    ref = signal.lfilter(q.num, q.den, x)
    assert np.max(np.abs(h - ref)) <= 1e-12 * np.max(np.abs(ref))
    assert np.all(h[:k] == 0.0)  # causal and delayed by k samples


def test_first_order_damper_kernel_closed_form():
    # D H: g(0) = (1-a)/T, g(j) = (1-a)(a^j - a^(j-1))/T for j >= 1.
    T, f0 = 1e-3, 25.0
    q = spring_damper_q(0.0, 1.0, f0, 1, 0, T)
    a = math.exp(-2 * math.pi * f0 * T)
    j = np.arange(1, 60)
    g = q.impulse_response(60)
    assert g[0] == pytest.approx((1 - a) / T, rel=1e-14)
    np.testing.assert_allclose(g[1:], (1 - a) * (a**j - a ** (j - 1)) / T, rtol=1e-12)


def test_factored_frequency_response_matches_polynomial_form():
    q = spring_damper_q(800.0, 3.0, 60.0, 3, 2, 1e-3)
    w = np.linspace(1.0, math.pi / 1e-3, 50)
    z = np.exp(1j * w * 1e-3)
    zi = 1 / z
    ref = np.polyval(q.num[::-1], zi) / np.polyval(q.den[::-1], zi)
    np.testing.assert_allclose(q.freq_response(w), ref, rtol=1e-10)


def test_baf_sum_is_q_at_minus_one_and_negative_for_odd_delay():
    # Eq. (51): the alternating sum of the impulse response equals Q(-1).
    q = spring_damper_q(1000.0, 5.0, 50.0, 3, 3, 1e-3)
    h = q.impulse_response(5000)
    alt = float(np.sum(h * (-1.0) ** np.arange(h.size)))
    assert q.baf_sum() == pytest.approx(alt, rel=1e-12)
    assert q.baf_sum() == pytest.approx(float(np.real(q.at(-1.0))), rel=1e-12)
    assert q.baf_sum() < 0  # odd k: (52) as printed would be vacuous


@pytest.mark.parametrize("n", [0, 1, 2, 3, 4])
def test_closed_form_l1_norm_equals_long_sum(n):
    q = spring_damper_q(700.0, 6.0, 30.0 if n else None, n, 1, 1e-3)
    total = float(np.sum(np.abs(q.impulse_response(20000))))
    assert q.l1_norm() == pytest.approx(total, rel=1e-12)


def test_l1_norm_is_piecewise_linear_in_k_for_negative_damping():
    q = spring_damper_q(0.0, -2.0, 50.0, 2, 0, 1e-3)
    g0, s1 = q.damper_l1_parts()
    for K in (0.0, 50.0, 2 * g0, 5000.0):
        qk = spring_damper_q(K, -2.0, 50.0, 2, 0, 1e-3)
        assert qk.l1_norm() == pytest.approx(abs(K - 2 * g0) + 2 * s1, rel=1e-13)


def test_general_law_l1_bracket_contains_the_exact_norm():
    # The spring-damper law given as a plain LTI law (repeated filter poles): the
    # truncated sum plus the Cauchy-Schwarz tail bound brackets the exact norm.
    sd = spring_damper_q(1200.0, 4.0, 20.0, 4, 2, 1e-3)
    gen = lti_q(sd.num, sd.den, 1e-3)
    res = l1_norm(gen, rel_tol=1e-10)
    exact = sd.l1_norm()
    assert res.lower <= exact * (1 + 1e-12)
    assert res.upper >= exact * (1 - 1e-12)
    assert res.upper - res.lower <= 1e-9 * exact


def test_unstable_general_law_has_no_l1_norm():
    with pytest.raises(ValueError, match="infinite"):
        l1_norm(lti_q([1.0], [1.0, -1.5], 1e-3))


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        (dict(f0=-5.0, n=2), "cut-off frequency f0 must be positive, got -5.0 Hz"),
        (dict(f0=0.0, n=1), "cut-off frequency f0 must be positive, got 0.0 Hz"),
        (dict(f0=50.0, n=-1), "filter order n must be an integer >= 0"),
        (dict(f0=None, n=2), "cut-off frequency f0 is required for filter order n = 2"),
        (
            dict(f0=50.0, n=1, K=float("nan")),
            "virtual stiffness K must be a finite number, got nan",
        ),
    ],
)
def test_bad_law_parameters_are_named(kwargs, message):
    args = dict(K=100.0, B=1.0, f0=50.0, n=1, k=0, T=1e-3)
    args.update(kwargs)
    with pytest.raises(ValueError, match=message.replace("(", r"\(").replace(")", r"\)")):
        spring_damper_q(**args)


def test_no_filter_is_valid_and_ignores_f0():
    a = spring_damper_q(100.0, 1.0, None, 0, 1, 1e-3)
    b = spring_damper_q(100.0, 1.0, 123.0, 0, 1, 1e-3)
    np.testing.assert_array_equal(a.num, b.num)
    assert a.f0 is None and b.f0 is None


def test_noncausal_general_law_is_rejected():
    with pytest.raises(ValueError, match="den\\[0\\] must be non-zero"):
        lti_q([1.0], [0.0, 1.0], 1e-3)
