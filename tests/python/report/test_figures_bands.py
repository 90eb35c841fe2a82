"""The report's K-B boundaries as bands over the model's uncertainty (issue #13): the
bands come from devices drawn from the model's covariance, hold the nominal boundary
inside where it is smooth, widen with the uncertainty, and vanish for a model that
records none; the region figure labels confident gains with their probability."""

from __future__ import annotations

import numpy as np

from hapticrig.model import load_model
from hapticrig.report.figures import boundary_bands, plot_regions


def _with_sigma(scale: float):
    d = load_model("phantom").to_dict()
    d["uncertainty"] = {
        "parameters": ["m_kg", "b_Ns_per_m", "c_N"],
        "covariance": (np.diag([2e-3, 5e-3, 2e-3]) ** 2 * scale**2).tolist(),
    }
    return type(load_model("phantom")).from_dict(d, "test")


def test_bands_bracket_the_nominal_boundaries_and_widen_with_the_uncertainty() -> None:
    from hapticrig.analysis.boundaries import boundary_curves

    Bs = np.linspace(0.2, 2.0, 8)
    nominal = boundary_curves(load_model("phantom"), 70.0, 2, Bs)
    narrow = boundary_bands(_with_sigma(1.0), 70.0, 2, Bs, draws=30)
    wide = boundary_bands(_with_sigma(3.0), 70.0, 2, Bs, draws=30)
    for name in ("uncoupled_stability", "quantization_passivity"):
        lo, hi = narrow[name]
        k = np.asarray(getattr(nominal, name))
        assert np.all(lo <= hi)
        assert np.mean((lo <= k) & (k <= hi)) >= 0.75, name
        assert np.sum(wide[name][1] - wide[name][0]) > np.sum(hi - lo)
    d = load_model("phantom").to_dict()
    for k in ("m_std_kg", "b_std_Ns_per_m", "c_std_N"):
        d[k] = None
    assert boundary_bands(type(load_model("phantom")).from_dict(d), 70.0, 2, Bs) is None


def test_region_figure_is_drawn_with_bands_and_the_gains_probability(tmp_path) -> None:
    model = _with_sigma(1.0)
    env = {
        "regions": [
            {"n": 2, "f0_Hz": [60.0, 80.0], "B_Ns_per_m": [0.5, 1.5], "K_N_per_m": [0.0, 1500.0]}
        ],
        "recommended": {
            "K_N_per_m": 1500.0,
            "B_Ns_per_m": 1.05,
            "f0_Hz": 70.0,
            "n": 2,
            "stiffest_K_N_per_m": 1751.0,
            "region": "B1",
            "probability": 0.99,
        },
    }
    out = plot_regions(model, env, tmp_path / "regions.png", band_draws=10)
    assert out.stat().st_size > 10_000


def test_the_report_states_the_recommended_gains_probability_or_margin(tmp_path) -> None:
    from hapticrig.report.demo_report import _gains_section

    model = _with_sigma(1.0)
    env = {
        "device_model": model.to_dict(),
        "model_hash": "sha256:" + "0" * 64,
        "criterion": "uncoupled stability (Eq. 22)",
        "margin": 1.0,
        "limit_basis": {
            "method": "confidence",
            "confidence": 0.99,
            "uncertainty_method": "ellipsoid",
        },
        "regions": [
            {"n": 2, "f0_Hz": [60.0, 80.0], "B_Ns_per_m": [0.5, 1.5], "K_N_per_m": [0.0, 1500.0]}
        ],
        "recommended": {
            "K_N_per_m": 1500.0,
            "B_Ns_per_m": 1.05,
            "f0_Hz": 70.0,
            "n": 2,
            "stiffest_K_N_per_m": 1751.0,
            "region": "B1",
            "probability": 0.99,
        },
    }
    sec = _gains_section(env, None, tmp_path)
    assert sec.tables[0].header[-1] == "stable with"
    assert sec.tables[0].rows[0][-1] == "P = 0.99"
    assert "probability 0.99" in sec.paragraphs[0] and "ellipsoid" in sec.paragraphs[0]
    del env["recommended"]["probability"], env["limit_basis"]
    env["margin"] = 0.8
    sec = _gains_section(env, None, tmp_path)
    assert sec.tables[0].rows[0][-1] == "margin 0.8"
    assert "margin 0.8 of the nominal model's limits" in sec.paragraphs[0]
