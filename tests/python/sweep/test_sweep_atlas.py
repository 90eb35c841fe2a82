"""Atlas plots, the report section, and validation on the simulator."""

from __future__ import annotations

import math

import numpy as np

from hapticrig.sweep import atlas_axes, chunk_plan, compute_chunk, group_points, parse_spec
from hapticrig.sweep.atlas import round_levels


def test_round_levels_are_1_2_3_5_decades_inside_the_range():
    assert round_levels(150.0, 3500.0) == [200, 300, 500, 1000, 2000, 3000]
    assert round_levels(0.0, 10.0) == [] and round_levels(5.0, math.inf) == []


def test_atlas_picks_the_two_axes_that_move_K_max_most():
    """Of three swept axes, the one along which log K does not change is left out."""
    spec = parse_spec(
        {
            "device": {
                "m": 0.25,
                "b": [0.1, 0.2, 0.3],
                "c": [0.1, 0.2],
                "delta": [1e-5, 2e-5, 4e-5, 8e-5],
                "T": 1e-3,
                "td": 0.0,
            }
        }
    )
    shape = tuple(len(a.values) for a in spec.axes)
    b = spec.axes[1].values[:, None, None]
    d = spec.axes[3].values[None, None, :]
    K = np.broadcast_to(1e3 * b / d * 1e-4, (3, 2, 4)).copy().reshape(shape)
    assert atlas_axes(spec, K) == [1, 3]


def test_validation_measures_the_uncoupled_boundary_at_each_optimum():
    """validate = true runs the Section VI-A stability ramp on the simulated device at
    each region's optimum: the measured uncoupled boundary is never below the region's
    K_max (every region lies inside uncoupled stability), and where uncoupled stability
    is what binds, it is within 5 % above it (friction only stabilizes)."""
    spec = parse_spec(
        {
            "device": {"m": 0.25, "b": 0.5, "c": 0.1, "delta": 5e-5, "T": 1e-3, "td": 3e-3},
            "compute": {
                "regions": ["A1", "B1", "B2"],
                "orders": [1],
                "search": "paper",
                "validate": True,
            },
        }
    )
    pts = spec.points()
    (task,) = chunk_plan(pts, group_points(pts, spec.compute), spec.compute, 1)
    rows = compute_chunk(task)["rows"]
    assert rows["error"] == [None, None, None]
    for K, measured, binding in zip(
        rows["K_max"], rows["measured_K_max"], rows["binding"], strict=True
    ):
        assert measured >= 0.999 * K
        if binding == "uncoupled_stability":
            assert measured <= 1.05 * K
    assert "uncoupled_stability" in rows["binding"]
