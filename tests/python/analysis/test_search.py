"""Stiffest rendering per region (Table I)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hapticrig.analysis import (
    PAPER_GRID,
    SearchGrid,
    classify,
    parse_region,
    region_sets,
    stiffest,
)
from hapticrig.analysis.regions import sup


@pytest.fixture(scope="module")
def table1(example):
    return stiffest(example, regions=("A1", "B1", "B2", "B2-eq52"), grid="paper")


@pytest.fixture(scope="module")
def continuous(example):
    return stiffest(example, regions=("A1", "B1", "B2"))


def test_table1_is_reproduced_node_for_node(table1):
    r = table1.regions
    # A1: 143 N/m at B = 0 (the filter is irrelevant there).
    assert r["A1"].K_max == pytest.approx(143.0, rel=5e-3)
    assert r["A1"].B == 0.0 and r["A1"].n is None and r["A1"].w0 is None
    # B1: 1063 N/m at B = 5.26, w0 = 314 rad/s, n = 3; limited by uncoupled stability.
    assert r["B1"].K_max == pytest.approx(1063.0, rel=5e-3)
    assert (round(r["B1"].B, 2), round(r["B1"].w0), r["B1"].n) == (5.26, 314, 3)
    assert r["B1"].binding == "uncoupled_stability"
    # B2: 1892 N/m at B = 14.74, w0 = 503 rad/s, n = 4; limited by the back-and-forth
    # (malicious-touch) condition read with the full interval, c > |Q(-1)| Delta.
    assert r["B2"].K_max == pytest.approx(1892.0, rel=5e-3)
    assert (round(r["B2"].B, 2), round(r["B2"].w0), r["B2"].n) == (14.74, 503, 4)
    assert r["B2"].binding == "malicious_touch_eq52"
    assert r["B2"].bounds["uncoupled_stability"] > r["B2"].K_max


def test_eq52_with_half_interval_does_not_give_table1(table1):
    # With c > |Q(-1)| Delta/2 the B2 optimum moves to the edge of the grid.
    b = table1.regions["B2-eq52"]
    assert b.K_max > 1.5 * table1.regions["B2"].K_max
    assert b.B == pytest.approx(20.0)


def test_grid_optimum_matches_exhaustive_evaluation(example):
    # The pruned, batched search equals the maximum over every node of the exact
    # per-node region sets (scalar path), and that K classifies inside B2.
    grid = SearchGrid(np.linspace(0.0, 20.0, 6), np.array([30.0, 80.0, 200.0]))
    res = stiffest(example, regions=("B2",), orders=(2, 4), grid=grid)
    best = max(
        sup(region_sets(example, B, f0, n, convention="table1").region("B", 2))
        for n in (2, 4)
        for B in grid.B
        for f0 in grid.f0
    )
    assert res.regions["B2"].K_max == pytest.approx(best, rel=1e-8)
    o = res.regions["B2"]
    r = classify(example, o.K_max, o.B, o.f0, o.n, baf_convention="table1")
    assert (r.stability_region, r.quantization_region) == ("B", 2)
    r = classify(example, o.K_max * 1.001, o.B, o.f0, o.n, baf_convention="table1")
    assert (r.stability_region, r.quantization_region) != ("B", 2)


def test_continuous_search_beats_the_grid_and_stays_inside(example, table1, continuous):
    # The global search over B in [0, 20] Ns/m, f0 in [1 Hz, Nyquist], n = 1..4 never
    # returns less than the paper grid, every answer classifies inside its region, and
    # each region carries the relative gap its branch and bound proved.
    for name in ("A1", "B1", "B2"):
        c = continuous.regions[name]
        assert c.K_max >= table1.regions[name].K_max * (1 - 1e-9)
        stab, quant, conv = parse_region(name)
        f0 = c.f0 if c.f0 is not None else None
        r = classify(example, c.K_max, c.B, f0, c.n or 0, baf_convention=conv)
        assert (r.stability_region, r.quantization_region) == (stab, quant)
        assert 0.0 <= c.B <= 20.0
        assert c.f0 is None or 1.0 <= c.f0 <= 500.0
        # every region closes to the default 1 % tolerance (B1 stayed at 0.82 while
        # its stable-island boxes at 1-3 Hz cut-offs could not be certified)
        assert c.certified_gap is not None and 0.0 <= c.certified_gap <= 1.05e-2, name
    # A1: the grid's 142.86 N/m (B = 0) is far from the global optimum, which a light
    # damper behind a fast filter reaches (~197 N/m); the gap closes to 1 %.
    a1 = continuous.regions["A1"]
    assert a1.K_max > 1.3 * table1.regions["A1"].K_max
    assert a1.certified_gap <= 1.5e-2
    assert (
        continuous.to_dict()["regions"]["B1"]["certified_gap"]
        == continuous.regions["B1"].certified_gap
    )


def test_search_reports_time_and_json(table1):
    d = table1.to_dict()
    assert set(d["regions"]) == {"A1", "B1", "B2", "B2-eq52"}
    assert d["elapsed_s"] > 0 and d["mode"] == "grid"
    assert all(math.isfinite(v["K_max"]) for v in d["regions"].values())
    assert all(v["certified_gap"] == 0.0 for v in d["regions"].values())


def test_paper_grid_is_the_papers():
    assert PAPER_GRID.B.size == 20 and PAPER_GRID.B[-1] == 20.0
    assert PAPER_GRID.f0[0] == 10.0 and PAPER_GRID.f0[-1] == 500.0 and PAPER_GRID.f0.size == 50


def test_bad_search_arguments(example):
    with pytest.raises(ValueError, match="orders must be filter orders >= 1"):
        stiffest(example, orders=(0,), grid="paper")
    with pytest.raises(ValueError, match="unknown grid 'fine'"):
        stiffest(example, grid="fine")


def test_empty_and_unbounded_regions(example):
    # A2 (passive but quantization-active) is empty for this display: passivity caps
    # K at 143 N/m, far below the quantization-passive limit c/Delta = 2000 N/m.
    res = stiffest(example, regions=("A2", "C4"), orders=(1,), grid="paper")
    assert res.regions["A2"].K_max == 0.0 and res.regions["A2"].binding == "empty"
    assert math.isinf(res.regions["C4"].K_max)


# -- plant elements (issue 14) ------------------------------------------------------------
_LAG_MODE = dict(
    m=0.25, b=0.5, c=0.1, delta=5e-5, T=1e-3, td=3e-3, amp_bw_hz=300.0,
    mode_f_hz=120.0, mode_zeta=0.02, mode_mass_ratio=0.4,
)  # fmt: skip


def test_grid_search_with_plant_elements_matches_exhaustive_evaluation(make_device):
    # With an amplifier lag and a mode the pruned, batched grid search (element G(z) in
    # the batch; the (52)/(53) budgets divided by the lag's tanh(pi f_a T) = 0.74, which
    # B3 is bound by) equals the maximum of the exact per-node region sets, and its
    # point classifies inside the region, just outside above it.
    dev = make_device(**_LAG_MODE)
    grid = SearchGrid(np.linspace(0.0, 20.0, 6), np.array([30.0, 80.0, 200.0]))
    # A1 at B = 0 is bound by uncoupled stability (124.2 N/m below the passive 142.9):
    # the lag is outside (13), so K_max prunes the A nodes too
    for region, binding in (
        ("A1", "uncoupled_stability"),
        ("B1", "quantization_passivity_eq44"),
        ("B3", "uncoupled_limit_cycles_eq53"),
    ):
        stab, quant, conv = parse_region(region)
        res = stiffest(dev, regions=(region,), orders=(2, 4), grid=grid)
        assert res.regions[region].binding == binding
        best = max(
            sup(region_sets(dev, B, f0, n, convention=conv).region(stab, quant))
            for n in (2, 4)
            for B in grid.B
            for f0 in grid.f0
        )
        o = res.regions[region]
        assert o.K_max == pytest.approx(best, rel=1e-8), region
        r = classify(dev, o.K_max, o.B, o.f0, o.n or 0, baf_convention=conv)
        assert (r.stability_region, r.quantization_region) == (stab, quant)
        r = classify(dev, o.K_max * 1.001, o.B, o.f0, o.n or 0, baf_convention=conv)
        assert (r.stability_region, r.quantization_region) != (stab, quant)


def test_continuous_search_with_plant_elements_is_certified_and_confirmed(make_device):
    # On a small box the certified search with the element plant returns a point the
    # exact per-point analysis classifies inside B1, at least the box's grid optimum,
    # with a proven gap whose upper bound is above the exact B1 supremum at random
    # points of the box.
    dev = make_device(**_LAG_MODE)
    box = dict(B_range=(2.0, 8.0), f0_range=(20.0, 80.0))
    res = stiffest(dev, regions=("B1",), orders=(2,), **box).regions["B1"]
    grid = SearchGrid(np.linspace(2.0, 8.0, 7), np.linspace(20.0, 80.0, 7))
    on_grid = stiffest(dev, regions=("B1",), orders=(2,), grid=grid).regions["B1"]
    assert res.K_max >= on_grid.K_max * (1 - 1e-9)
    r = classify(dev, res.K_max, res.B, res.f0, res.n)
    assert (r.stability_region, r.quantization_region) == ("B", 1)
    assert res.certified_gap is not None and 0.0 <= res.certified_gap <= 1.05e-2
    ub = res.K_max * (1.0 + res.certified_gap)
    rng = np.random.default_rng(13)
    for B, f0 in zip(rng.uniform(2.0, 8.0, 8), rng.uniform(20.0, 80.0, 8), strict=True):
        k = sup(region_sets(dev, B, f0, 2, convention="table1").region("B", 1))
        assert k <= ub * (1 + 1e-9)


def test_grid_quantization_bounds_equal_the_lag_attenuated_intervals(make_device):
    # The grid's closed-form upper ends of (44), (52), (53) are the exact intervals'
    # upper ends at every node; with a 300 Hz lag |Q|_BAF is attenuated by
    # tanh(pi 300 T) = 0.74, so the (52)/(53) ends are higher than the rigid device's.
    from hapticrig.analysis.search import _grid_quant_hi

    dev = make_device(**_LAG_MODE)
    rigid = make_device(**{k: _LAG_MODE[k] for k in ("m", "b", "c", "delta", "T", "td")})
    grid = SearchGrid(np.array([0.0, 3.0, 12.0]), np.array([30.0, 200.0]))
    for n in (1, 3):
        hi = _grid_quant_hi(dev, grid, n, "table1")
        hi_rigid = _grid_quant_hi(rigid, grid, n, "table1")
        for i, B in enumerate(grid.B):
            for j, f0 in enumerate(grid.f0):
                sets = region_sets(dev, B, f0, n, convention="table1")
                for q, iv in ((1, sets.q1), (2, sets.q_malicious_free), (3, sets.q_uncoupled_free)):
                    assert hi[q][i, j] == pytest.approx(sup(iv), rel=1e-12, abs=1e-9)
                assert hi[2][i, j] >= hi_rigid[2][i, j] and hi[3][i, j] >= hi_rigid[3][i, j]
        # at B = 0 the (52) end is c/(Delta att) against the rigid c/Delta
        att = math.tanh(math.pi * 300.0 * dev.T)
        assert hi[2][0, :] == pytest.approx(hi_rigid[2][0, :] / att, rel=1e-12)


def test_continuous_a1_with_an_amplifier_lag_is_bounded_by_stability_too(make_device):
    # With a lag, passivity (13) (which does not see it) no longer implies uncoupled
    # stability: the A1 optimum of a light damper behind a fast filter is confirmed by
    # the exact classification (bound by uncoupled stability, 191.8 N/m, just below the
    # passive 191.83), and the certificate closes to 1 % (its boxes are bounded by the
    # uncoupled K_max bound as well as the passive one; with the passive one alone the
    # gap stays at 2.9 %).
    dev = make_device(**_LAG_MODE)
    res = stiffest(dev, regions=("A1",), orders=(1,), B_range=(0.0, 1.0), f0_range=(200.0, 500.0))
    a1 = res.regions["A1"]
    r = classify(dev, a1.K_max, a1.B, a1.f0, a1.n or 0)
    assert (r.stability_region, r.quantization_region) == ("A", 1)
    assert a1.certified_gap is not None and 0.0 <= a1.certified_gap <= 1.05e-2
    rng = np.random.default_rng(15)
    for B, f0 in zip(rng.uniform(0.0, 1.0, 6), rng.uniform(200.0, 500.0, 6), strict=True):
        k = sup(region_sets(dev, B, f0, 1, convention="table1").region("A", 1))
        assert k <= a1.K_max * (1.0 + a1.certified_gap) * (1 + 1e-9)


def test_recheck_refuses_a_returned_point_outside_its_region(example, table1):
    """Every returned optimum is re-classified: B1 is bound by uncoupled stability,
    so 1 % above its K_max the loop is unstable (C) and the re-check refuses the
    point naming the region and the configuration, through the array classifier
    (default passivity grid) and through the per-configuration path (another grid)."""
    from hapticrig.analysis.errors import BoundaryPrecisionError
    from hapticrig.analysis.search import DEFAULT_OPTIONS, SearchOptions, _recheck

    o = table1.regions["B1"]
    _recheck(example, [("B1", o, o.f0, o.n)], DEFAULT_OPTIONS)  # the optimum passes
    bad = o._replace(K_max=o.K_max * 1.01)
    for opts in (DEFAULT_OPTIONS, SearchOptions(n_theta=1024)):
        with pytest.raises(
            BoundaryPrecisionError,
            match=r"region B1: K = 10[0-9.]+ N/m at B = 5\.26316 Ns/m, f0 = 50 Hz, n = 3 "
            r"classifies as C1",
        ):
            _recheck(example, [("B1", bad, o.f0, o.n)], opts)


def test_spring_alone_has_one_passive_interval_at_every_filter(example):
    """At B = 0 the law is K alone, so its passive K-interval cannot depend on the
    damper's filter: bit-identical at every (f0, n), which is what lets the search
    compute it once for all filter orders."""
    from hapticrig.analysis.passivity import passivity_k_interval

    ref = passivity_k_interval(example, 0.0, None, 0, 512)
    assert ref[1] == pytest.approx(142.857, rel=1e-5)  # b / (T/2 + t_d) of Table I's A1
    for f0, n in ((10.0, 1), (37.0, 2), (250.0, 3), (500.0, 4)):
        assert passivity_k_interval(example, 0.0, f0, n, 512) == ref
