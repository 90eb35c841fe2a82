"""The sweep spec: axes, their product, normalized axes and errors naming the key."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hapticrig.sweep import load_spec, parse_spec

BASE = {"m": 0.25, "b": 0.5, "c": 0.1, "delta": 5e-5, "T": 1e-3, "td": 3e-3}


def _spec(device=None, normalized=None, compute=None):
    doc = {"device": {**BASE, **(device or {})}}
    for key in [k for k, v in (device or {}).items() if v is None]:
        del doc["device"][key]
    if normalized is not None:
        doc["normalized"] = normalized
    if compute is not None:
        doc["compute"] = compute
    return parse_spec(doc)


def test_the_issue_example_is_a_product_of_its_axes(tmp_path):
    """The issue's spec: 3 b x 20 delta (log-spaced) x 3 T x 3 td = 540 points, the last
    axis varying fastest, delta from 1 um to 100 um geometrically."""
    p = tmp_path / "s.toml"
    p.write_text(
        """
[device]
m = 0.25
b = [0.2, 0.5, 1.0]
c = 0.1
delta = {start = 1e-6, stop = 1e-4, num = 20, log = true}
T = [1e-3, 5e-4, 2.5e-4]
td = [0.0, 1e-3, 3e-3]
[compute]
regions = ["A1", "B1", "B2"]
search = "continuous"
validate = false
"""
    )
    spec = load_spec(p)
    assert spec.n_points == 540
    assert [a.name for a in spec.swept] == ["b", "delta", "T", "td"]
    delta = spec.axes[3]
    assert delta.log and math.isclose(delta.values[1] / delta.values[0], 100 ** (1 / 19))
    pts = spec.points()
    assert pts["td"][:3].tolist() == [0.0, 1e-3, 3e-3] and pts["b"][-1] == 1.0
    assert len({tuple(pts[k][i] for k in pts) for i in range(540)}) == 540


def test_normalized_axes_give_the_physical_parameters():
    """b = bT_m m/T, td = td_T T, c = cT2_mdelta m delta / T^2 at every point."""
    spec = _spec(
        {"b": None, "td": None, "c": None, "T": [1e-3, 2.5e-4]},
        normalized={"bT_m": [0.002, 0.004], "td_T": 3.0, "cT2_mdelta": 0.008},
    )
    pts = spec.points()
    assert np.allclose(pts["b"] * pts["T"] / pts["m"], np.tile([0.002, 0.004], 2))
    assert np.allclose(pts["td"], 3.0 * pts["T"])
    assert np.allclose(pts["c"], 0.008 * 0.25 * 5e-5 / pts["T"] ** 2)
    assert spec.compute.ranges == "scaled"


@pytest.mark.parametrize(
    ("device", "normalized", "compute", "message"),
    [
        ({"m": -0.1}, None, None, "[device] m must be > 0 kg, got -0.1"),
        ({"zeta": 1.0}, None, None, "[device]: unknown keys ['zeta']"),
        ({"td": None}, None, None, "[device]: missing ['td']"),
        ({"b": []}, None, None, "[device] b: the list is empty"),
        ({"b": [0.1, 0.1]}, None, None, "[device] b: repeated values"),
        ({"b": "0.5"}, None, None, "[device] b must be a number, got '0.5'"),
        (
            {"delta": {"start": 0.0, "stop": 1e-4, "num": 3, "log": True}},
            None,
            None,
            "a log range needs start and stop > 0",
        ),
        ({"T": {"start": 1e-3, "stop": 2e-3}}, None, None, "a range is {start, stop, num, log"),
        ({}, {"bT_m": 0.002}, None, "[device] b and [normalized] bT_m both given"),
        ({}, {"kt": 1.0}, None, "[normalized]: unknown keys ['kt']"),
        ({}, None, {"regions": ["Z9"]}, "[compute] regions:"),
        ({}, None, {"search": "grid"}, '[compute] search must be "continuous" or "paper"'),
        ({}, None, {"validate": 1}, "[compute] validate must be true or false, got 1"),
        ({}, None, {"orders": [0]}, "[compute] orders must be a list of filter orders >= 1"),
        ({}, None, {"f0_range": [0, 10]}, "[compute] f0_range must be [lo, hi] with hi > lo > 0"),
        ({}, None, {"chunk_designs": 0}, "[compute] chunk_designs must be an integer >= 1"),
        ({}, None, {"speed": 1}, "[compute]: unknown keys ['speed']"),
    ],
)
def test_bad_specs_are_refused_naming_the_key(device, normalized, compute, message):
    with pytest.raises(ValueError) as err:
        _spec(device, normalized, compute)
    assert message in str(err.value)


def test_a_bad_file_is_named(tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text("[device\nm = 1")
    with pytest.raises(ValueError, match="bad.toml: not valid TOML"):
        load_spec(p)
    p.write_text("[device]\nm = 0\n")
    with pytest.raises(ValueError, match=r"bad.toml: \[device\]: missing"):
        load_spec(p)
