"""Classification into regions A/B/C x 1/2/3/4 (Figs. 4, 5)."""

from __future__ import annotations

import json
import math

import pytest

from hapticrig.analysis import classify, parse_region, region_sets

KEYS = (
    "sampled_data_passive",
    "uncoupled_stable",
    "quantization_error_passive",
    "no_malicious_limit_cycles",
    "no_uncoupled_limit_cycles",
    "stability_region",
    "quantization_region",
    "gain_margin",
    "l1_norm",
    "baf_sum",
)


def test_classification_keys_and_types(example):
    d = classify(example, 1000.0, 5.26, 50.0, 3).to_dict()
    for key in KEYS:
        assert key in d
    for key in KEYS[:5]:
        assert isinstance(d[key], bool)
    assert d["stability_region"] == "B" and d["quantization_region"] == 1


@pytest.mark.parametrize(
    ("K", "B", "f0", "n", "expect"),
    [
        (100.0, 0.0, None, 0, ("A", 1)),  # passive spring: K < b/(T/2 + td) = 142.9
        (1000.0, 5.26, 50.0, 3, ("B", 1)),  # Table I B1 neighbourhood
        (1800.0, 14.74, 80.0, 4, ("B", 2)),  # Table I B2 neighbourhood
        (3000.0, 0.0, None, 0, ("C", 2)),  # unstable; c/Delta < K < 2 c/Delta = 4000
        (4500.0, 0.0, None, 0, ("C", 3)),  # 4000 < K < 2 (c + b Delta/T)/Delta = 5000
        (6000.0, 0.0, None, 0, ("C", 4)),
    ],
)
def test_region_of_known_points(example, K, B, f0, n, expect):
    r = classify(example, K, B, f0, n)
    assert (r.stability_region, r.quantization_region) == expect


def test_regions_are_nested_like_fig5(example):
    # Region 1 implies no malicious-touch cycles, which implies no uncoupled ones.
    for K in (100.0, 1500.0, 2500.0, 4500.0, 9000.0):
        r = classify(example, K, 2.0, 40.0, 2)
        assert (not r.quantization_error_passive) or r.no_malicious_limit_cycles
        assert (not r.no_malicious_limit_cycles) or r.no_uncoupled_limit_cycles
        assert (not r.sampled_data_passive) or r.uncoupled_stable


def test_region_sets_agree_with_pointwise_classification(example):
    B, f0, n = 6.0, 45.0, 3
    sets = region_sets(example, B, f0, n, convention="abs")
    for K in (50.0, 400.0, 900.0, 1200.0, 2600.0, 4100.0):
        r = classify(example, K, B, f0, n, baf_convention="abs")
        name = f"{r.stability_region}{r.quantization_region}"
        s, q, _ = parse_region(name)
        assert any(lo < K < hi for lo, hi in sets.region(s, q)), name


def test_unknown_region_name_lists_the_choices():
    with pytest.raises(ValueError, match="unknown region 'D7'.*A1, A2"):
        parse_region("D7")
    assert parse_region("b2-eq52") == ("B", 2, "abs")
    assert parse_region("B2") == ("B", 2, "table1")


def test_non_finite_gain_margin_becomes_null_in_json(make_device):
    d = classify(make_device(td=0.0), 10.0, 0.0, None, 0).to_dict()
    assert d["gain_margin"] is None or math.isfinite(d["gain_margin"])


def test_classification_says_how_each_condition_treats_the_plant_elements(make_device):
    # A rigid model has no notes; a mode keeps (13) as a sufficient condition, an
    # amplifier lag is outside (13) ("rigid model only"), jitter outside (44)-(53).
    assert classify(make_device(), 300.0, 2.0, 50.0, 2).plant_notes == ()
    mode = make_device(mode_f_hz=80.0, mode_zeta=0.05, mode_mass_ratio=0.3)
    notes = classify(mode, 300.0, 2.0, 50.0, 2).plant_notes
    assert any(n.startswith("passivity (13): mode: general, sufficient") for n in notes)
    assert any(n.startswith("stability (21)/(22): mode: exact") for n in notes)
    amp = classify(make_device(amp_bw_hz=300.0, enc_jitter_counts=0.3), 300.0, 2.0, 50.0, 2)
    assert any(
        n.startswith("passivity (13): amplifier lag: rigid model only") for n in amp.plant_notes
    )
    assert any("encoder jitter: rigid model only" in n for n in amp.plant_notes)
    d = amp.to_dict()
    assert d["plant_notes"] == list(amp.plant_notes)
    json.dumps(d)
