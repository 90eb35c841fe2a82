"""The normalized groups of the boundary: devices related by a change of units of
mass, time and length have the same stiffest gains in K T^2/m, B T/m, f0 T, and
the sweep searches each normalized design once."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hapticrig._core import DeviceModel

from hapticrig.analysis import stiffest
from hapticrig.sweep import chunk_plan, compute_chunk, group_points, parse_spec, search_problem
from hapticrig.sweep.spec import ComputeSettings

EXAMPLE = dict(m=0.25, b=0.5, c=0.1, delta=5e-5, T=1e-3, td=3e-3)


def _scaled(p: dict, mu: float, sigma: float, lam: float) -> dict:
    """The device in units of mass mu, time sigma, length lambda."""
    return dict(
        m=p["m"] * mu,
        b=p["b"] * mu / sigma,
        c=p["c"] * mu * lam / sigma**2,
        delta=p["delta"] * lam,
        T=p["T"] * sigma,
        td=p["td"] * sigma,
    )


def _normalized_optima(p: dict, compute: ComputeSettings) -> dict:
    prob = search_problem(compute, p["m"], p["T"])
    res = stiffest(
        DeviceModel(name="t", **p),
        regions=compute.regions,
        orders=compute.orders,
        grid=prob.grid,
        B_range=prob.B_range,
        f0_range=prob.f0_range,
        options=prob.options,
    )
    return {
        k: (
            r.K_max * p["T"] ** 2 / p["m"],
            r.B * p["T"] / p["m"],
            (r.f0 or 0.0) * p["T"],
            r.n,
            r.binding,
        )
        for k, r in res.regions.items()
    }


@pytest.mark.parametrize(("mu", "sigma", "lam"), [(2.0, 0.5, 3.0), (0.4, 4.0, 0.1)])
def test_scaled_devices_have_the_same_normalized_stiffest_gains(mu, sigma, lam):
    """The example device and one in other units of mass, time and length (the paper
    grid scaled with them) give the same K T^2/m, B T/m, f0 T, order and binding in
    A1, B1 and B2, to 1e-12."""
    compute = ComputeSettings(
        regions=("A1", "B1", "B2"), orders=(1, 2), search="paper", ranges="scaled"
    )
    a = _normalized_optima(EXAMPLE, compute)
    b = _normalized_optima(_scaled(EXAMPLE, mu, sigma, lam), compute)
    for region in compute.regions:
        ka, kb = a[region], b[region]
        assert ka[0] > 0
        for x, y in zip(ka[:3], kb[:3], strict=True):
            assert math.isclose(x, y, rel_tol=1e-12, abs_tol=1e-15), (region, ka, kb)
        assert ka[3:] == kb[3:]


def test_physical_ranges_share_a_design_only_under_length_scaling():
    """With the same B and f0 ranges at every point, two devices are one normalized
    problem only if m and T agree (then c/delta is what matters); with scaled ranges
    every point with equal b T/m, t_d/T and c T^2/(m delta) is."""
    pts = {k: np.array([v] * 3) for k, v in EXAMPLE.items()}
    twin = _scaled(EXAMPLE, 1.0, 1.0, 2.0)  # c and delta doubled
    other = _scaled(EXAMPLE, 2.0, 0.5, 1.0)  # other mass and time units
    for k in EXAMPLE:
        pts[k][1] = twin[k]
        pts[k][2] = other[k]
    assert group_points(pts, ComputeSettings(ranges="physical")).tolist() == [0, 0, 1]
    assert group_points(pts, ComputeSettings(ranges="scaled")).tolist() == [0, 0, 0]


def test_normalized_axes_are_searched_once_per_design_and_rescaled():
    """A [normalized] sweep over b T/m with three (m, T) realizations of each value
    needs a third of the searches; every rescaled row equals the search run directly
    at its own point (K_max to 1e-9), and the normalized columns equal the axis."""
    spec = parse_spec(
        {
            "device": {"m": [0.25, 0.5], "T": [1e-3, 5e-4], "delta": 5e-5},
            "normalized": {"bT_m": [0.001, 0.002], "td_T": 2.0, "cT2_mdelta": 0.008},
            "compute": {"regions": ["B1"], "orders": [1], "search": "paper"},
        }
    )
    assert spec.compute.ranges == "scaled"
    points = spec.points()
    design = group_points(points, spec.compute)
    assert spec.n_points == 8 and int(design.max()) + 1 == 2  # 75 % of the searches saved
    (task,) = chunk_plan(points, design, spec.compute, chunk_designs=2)
    res = compute_chunk(task)
    assert res["searches"] == 2
    rows = res["rows"]
    for i in range(len(rows["point"])):
        p = {k: rows[k][i] for k in ("m", "b", "c", "delta", "T", "td")}
        assert math.isclose(rows["bT_m"][i], p["b"] * p["T"] / p["m"], rel_tol=1e-12)
        assert math.isclose(rows["td_T"][i], 2.0, rel_tol=1e-12)
        direct = _normalized_optima(p, spec.compute)["B1"]
        assert math.isclose(rows["KT2_m"][i], direct[0], rel_tol=1e-9), (p, rows["K_max"][i])
        K_direct = direct[0] * p["m"] / p["T"] ** 2
        assert math.isclose(rows["K_max"][i], K_direct, rel_tol=1e-9)
        assert rows["binding"][i] == direct[4] and rows["n"][i] == direct[3]


def test_default_chunks_give_each_worker_work_and_stay_short():
    """Without chunk_designs, a sweep is cut into >= 4 chunks per worker when it has
    the designs for it, and a chunk holds at most about a minute of searches."""
    from hapticrig.sweep.execute import _auto_chunk

    paper = ComputeSettings(search="paper")
    assert _auto_chunk(540, 2, paper) == 64  # capped: 64 x ~0.4 s
    assert _auto_chunk(540, 2, ComputeSettings()) == 8  # continuous: 8 x ~12 s
    assert _auto_chunk(540, 2, paper._replace(validate=True)) == 16
    assert _auto_chunk(80, 2, paper) == 10  # 8 chunks for 2 workers
    assert _auto_chunk(3, 2, paper) == 3
