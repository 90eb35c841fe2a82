"""Design sweeps on Dask: the stiffest gains over a product of device parameters.

Typical use::

    from hapticrig.sweep import load_spec, run_sweep

    spec = load_spec("design.toml")
    run_sweep(spec, "out/")                          # a local Dask cluster
    run_sweep(spec, "out/", scheduler="tcp://host:8786")

Modules: :mod:`.spec` (the TOML spec), :mod:`.normalized` (the groups and the
deduplication they allow), :mod:`.execute` (chunks, Dask, parquet, resume),
:mod:`.atlas` (plots). Nothing of Dask reaches :mod:`hapticrig.analysis`: a
chunk is a plain map of :func:`hapticrig.analysis.stiffest` over its points.
"""

from __future__ import annotations

from .atlas import atlas_axes, plot_atlas, report_section, round_levels
from .execute import (
    COLUMNS,
    ChunkTask,
    SweepSummary,
    chunk_plan,
    compute_chunk,
    read_results,
    run_sweep,
)
from .normalized import DesignGroups, SearchProblem, design_groups, group_points, search_problem
from .spec import (
    DEVICE_KEYS,
    NORMALIZED_KEYS,
    Axis,
    ComputeSettings,
    SweepSpec,
    load_spec,
    parse_spec,
)

__all__ = [
    "COLUMNS",
    "DEVICE_KEYS",
    "NORMALIZED_KEYS",
    "Axis",
    "ChunkTask",
    "ComputeSettings",
    "DesignGroups",
    "SearchProblem",
    "SweepSpec",
    "SweepSummary",
    "atlas_axes",
    "chunk_plan",
    "compute_chunk",
    "design_groups",
    "group_points",
    "load_spec",
    "parse_spec",
    "plot_atlas",
    "read_results",
    "report_section",
    "round_levels",
    "run_sweep",
    "search_problem",
]
