"""Confident stiffness limits: below the (1 - P) quantile of the exact limit over the
model's uncertainty (checked against brute-force sampling), not far below it when the
uncertainty is small, and refused with a named fix when P or the model is unusable."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from hapticrig.analysis.region_limits import region_k_limit
from hapticrig.analysis.uncertainty import (
    check_confidence,
    confident_k_max,
    parameter_uncertainty,
    perturbed_model,
    sample_k_max,
    wilks_draws,
    wilks_order,
)
from hapticrig.model import load_model


def _b1(m, B, f0, n):
    return region_k_limit(m, B, f0, n, "B1")


@pytest.fixture(scope="module")
def uncertain_phantom():
    """The Phantom with a correlated (m, b, c) uncertainty block of an identification."""
    model = load_model("phantom")
    d = model.to_dict()
    sd = np.array([0.002, 0.005, 0.006])
    corr = np.array([[1.0, 0.5, -0.3], [0.5, 1.0, 0.2], [-0.3, 0.2, 1.0]])
    cov = corr * np.outer(sd, sd)
    d["uncertainty"] = {
        "parameters": ["m_kg", "b_Ns_per_m", "c_N"],
        "mean": [d["m_kg"], d["b_Ns_per_m"], d["c_N"]],
        "std": sd.tolist(),
        "covariance": cov.tolist(),
        "method": "test",
    }
    return type(model).from_dict(d, "test")


@pytest.mark.parametrize(("B", "f0", "n"), [(1.05, 70.0, 2), (2.0, 30.0, 3)])
def test_confident_limits_are_below_the_brute_force_quantile(uncertain_phantom, B, f0, n):
    """Pr[K_max(theta) >= K_c] >= P: both methods give K_c at or below the 1 % quantile
    of 1000 exact limits of devices drawn from the uncertainty, and the ellipsoid
    (chi2 radius in 3 dimensions) is within 15 % of it for this small uncertainty."""
    brute = sample_k_max(_b1, uncertain_phantom, B, f0, n, draws=1000, seed=11)
    q = float(np.quantile(brute, 0.01))
    ell = confident_k_max(_b1, uncertain_phantom, B, f0, n, confidence=0.99)
    smp = confident_k_max(
        _b1, uncertain_phantom, B, f0, n, confidence=0.99, method="sampling", seed=3
    )
    assert ell.K_confident <= q
    assert smp.K_confident <= q
    assert ell.K_confident >= 0.85 * q
    assert ell.K_confident <= ell.K_nominal
    assert ell.detail["uncertainty_source"] == "model uncertainty"
    assert smp.detail["draws"] == 299 and smp.detail["order_statistic"] == 1


def test_wilks_order_statistic_bounds_the_quantile_with_the_stated_confidence() -> None:
    """The k-th smallest of N draws is below the (1 - P) quantile with probability
    Pr[Binomial(N, 1 - P) >= k] >= 0.95; 299 draws are the fewest for k = 1 at P = 0.99."""
    assert wilks_draws(0.99) == 299
    assert wilks_order(298, 0.99) == 0
    assert wilks_order(299, 0.99) == 1
    k = wilks_order(2000, 0.99)
    assert stats.binom.sf(k - 1, 2000, 0.01) >= 0.95 > stats.binom.sf(k, 2000, 0.01)


def test_delay_uncertainty_takes_every_sample_count_in_the_ellipsoid_shadow() -> None:
    """With t_d uncertain (sigma 0.4 samples) the worst case covers the delays up to
    t_d + r sigma and the limit drops below the nominal one (K_max falls with delay)."""
    model = load_model("phantom")
    d = model.to_dict()
    d["td_s"] = 0.002
    d["uncertainty"] = {
        "parameters": ["m_kg", "b_Ns_per_m", "c_N", "td_s"],
        "covariance": np.diag([1e-6, 1e-6, 1e-6, (0.4e-3) ** 2]).tolist(),
    }
    m = type(model).from_dict(d, "test")
    lim = confident_k_max(_b1, m, 1.0, 50.0, 2, confidence=0.99)
    assert max(lim.detail["delays_s"]) == pytest.approx(0.004)
    assert min(lim.detail["delays_s"]) == pytest.approx(0.0)
    assert lim.K_confident <= _b1(perturbed_model(m, {"td_s": 0.004}), 1.0, 50.0, 2)


def test_bad_confidence_and_models_without_uncertainty_are_refused_naming_the_fix() -> None:
    for p in (0.0, 1.0, 1.5, float("nan")):
        with pytest.raises(ValueError, match=r"--confidence must be a probability in the open"):
            check_confidence(p)
    with pytest.raises(ValueError, match=r"got 1.5; e.g. --confidence 0.99"):
        check_confidence(1.5)
    d = load_model("phantom").to_dict()
    for k in ("m_std_kg", "b_std_Ns_per_m", "c_std_N"):
        d[k] = None
    bare = type(load_model("phantom")).from_dict(d, "bare")
    with pytest.raises(ValueError, match=r"records no uncertainty .*use --margin"):
        parameter_uncertainty(bare)
    with pytest.raises(ValueError, match=r"uncertainty method must be one of"):
        confident_k_max(_b1, load_model("phantom"), 1.0, 50.0, 2, method="guess")
    with pytest.raises(ValueError, match=r"10 draws are too few .*need at least 299"):
        confident_k_max(_b1, load_model("phantom"), 1.0, 50.0, 2, method="sampling", draws=10)


def test_an_uncertainty_without_the_bootstrap_is_flagged_as_likely_optimistic() -> None:
    from hapticrig.analysis.uncertainty import uncertainty_warning

    d = load_model("phantom").to_dict()
    d["uncertainty"] = {
        "parameters": ["m_kg"],
        "covariance": [[1e-6]],
        "bootstrap_resamples": 0,
    }
    assert "identify with --bootstrap 30" in uncertainty_warning(d)
    d["uncertainty"]["bootstrap_resamples"] = 30
    assert uncertainty_warning(d) is None
    assert uncertainty_warning(load_model("phantom")) is None
