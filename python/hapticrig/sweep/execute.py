"""Running a sweep on Dask: chunks of normalized designs, results per chunk, resume.

The client (:func:`run_sweep`) expands the spec into design points, groups the
points that share a normalized design (:func:`~hapticrig.sweep.normalized.group_points`),
and cuts the designs into chunks of ``chunk_designs``. Each chunk is one Dask
task, :func:`compute_chunk`, a plain function of the points: it calls
:func:`hapticrig.analysis.stiffest` (the function ``hapticrig limits`` calls) once per
design at the design's first point and rescales the optimum to every other point
of the design; with ``validate = true`` it also measures the uncoupled boundary
at each point's optimum on the simulator
(:func:`hapticrig.experiments.measure_uncoupled_k_max`). A point whose
computation raises is recorded with its error, not fatal.

The client writes each finished chunk to ``DIR/chunks/chunk-NNNNNN.parquet``
(atomically), so an interrupted sweep keeps every finished chunk and a rerun
with the same ``--out`` computes only the missing ones. At the end the chunks
are merged into ``DIR/results.parquet`` and ``DIR/sweep.json`` records the spec,
versions, timings, workers and failures. Workers write nothing: a cluster's
workers need not share a file system with the client.
"""

from __future__ import annotations

import json
import math
import os
import platform
import socket
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from .normalized import group_points, search_problem
from .spec import DEVICE_KEYS, ComputeSettings, SweepSpec

__all__ = [
    "COLUMNS",
    "ChunkTask",
    "SweepSummary",
    "chunk_plan",
    "compute_chunk",
    "read_results",
    "run_sweep",
]

#: Columns of results.parquet (``measured_K_max`` only when validating).
COLUMNS = (
    "point",
    "design",
    "computed",
    *DEVICE_KEYS,
    "region",
    "K_max",
    "B",
    "f0",
    "n",
    "binding",
    "certified_gap",
    "KT2_m",
    "BT_m",
    "f0T",
    "bT_m",
    "td_T",
    "cT2_mdelta",
    "error",
)

_FLOAT_COLS = (
    *DEVICE_KEYS,
    "K_max",
    "B",
    "f0",
    "certified_gap",
    "KT2_m",
    "BT_m",
    "f0T",
    "bT_m",
    "td_T",
    "cT2_mdelta",
    "measured_K_max",
)


class ChunkTask(NamedTuple):
    """One Dask task: a run of consecutive normalized designs.

    Attributes
    ----------
    index : int
        Chunk number (its file is ``chunks/chunk-{index:06d}.parquet``).
    point : numpy.ndarray of int
        Point indices, grouped by design (first point of each design first).
    design : numpy.ndarray of int
        Design id of each point.
    params : dict of numpy.ndarray
        m, b, c, delta, T, td of each point [SI].
    compute : ComputeSettings
    """

    index: int
    point: np.ndarray
    design: np.ndarray
    params: dict[str, np.ndarray]
    compute: ComputeSettings


class SweepSummary(NamedTuple):
    """What :func:`run_sweep` did.

    Attributes
    ----------
    out : Path
        The output directory.
    n_points, n_designs : int
        Design points and distinct normalized designs (searches needed).
    n_chunks, chunks_run, chunks_skipped, chunks_failed : int
        Chunks in the plan, run now, already done (resume), lost to a task error.
    n_failed_rows : int
        Rows recorded with an error.
    wall_s : float
        Wall time of this run [s], cluster start included.
    workers : int
        Dask workers used.
    """

    out: Path
    n_points: int
    n_designs: int
    n_chunks: int
    chunks_run: int
    chunks_skipped: int
    chunks_failed: int
    n_failed_rows: int
    wall_s: float
    workers: int


# -- the task ---------------------------------------------------------------------------
def _clean(x: Any) -> float:
    if x is None:
        return math.nan
    x = float(x)
    return x if math.isfinite(x) or math.isinf(x) else math.nan


def _validate_point(p: dict[str, float], B: float, f0: float | None, n: int | None) -> float:
    from ..device import DeviceSpec
    from ..experiments import measure_uncoupled_k_max

    device = DeviceSpec.parse("sim://example").with_keys(p, what="design parameters")
    res = measure_uncoupled_k_max(str(device), B, f0 if n else None, int(n or 0))
    return float(res.measured_K_max)


def compute_chunk(task: ChunkTask) -> dict[str, Any]:
    """Compute one chunk: the stiffest gains of every point, per region.

    Parameters
    ----------
    task : ChunkTask

    Returns
    -------
    dict
        ``rows`` (dict of column lists, one row per (point, region)), ``compute_s``
        (wall time inside the task [s]), ``cpu_s`` (its process CPU time [s]),
        ``searches`` (stiffest calls made), ``worker`` (host:pid).
    """
    from .._core import DeviceModel
    from ..analysis import stiffest

    t0 = time.perf_counter()
    cpu0 = time.process_time()
    c = task.compute
    cols: dict[str, list[Any]] = {k: [] for k in COLUMNS}
    if c.validate:
        cols["measured_K_max"] = []
    searches = 0
    order = np.arange(task.point.size)
    starts = np.flatnonzero(np.r_[True, task.design[1:] != task.design[:-1]])
    ends = np.r_[starts[1:], task.point.size]
    for s, e in zip(starts, ends, strict=True):
        members = order[s:e]
        rep = {k: float(task.params[k][members[0]]) for k in DEVICE_KEYS}
        result = None
        error = None
        try:
            model = DeviceModel(name="sweep", **rep)
            prob = search_problem(c, rep["m"], rep["T"])
            searches += 1
            result = stiffest(
                model,
                regions=c.regions,
                orders=c.orders,
                grid=prob.grid,
                B_range=prob.B_range,
                f0_range=prob.f0_range,
                options=prob.options,
            )
        except Exception as exc:  # recorded per point, the sweep goes on
            error = f"{type(exc).__name__}: {exc}"
        for j in members:
            p = {k: float(task.params[k][j]) for k in DEVICE_KEYS}
            mu = p["m"] / rep["m"]
            sigma = p["T"] / rep["T"]
            for region in c.regions:
                row_err = error
                K = B = f0 = gap = math.nan
                n = binding = None
                if result is not None:
                    r = result.regions[region]
                    K = _clean(r.K_max) * mu / sigma**2
                    B = _clean(r.B) * mu / sigma
                    f0 = _clean(r.f0) / sigma
                    n = None if r.n is None else int(r.n)
                    binding = r.binding
                    # relative (K_max proven within a factor 1 + gap): invariant under the
                    # scaling that maps this point onto the design's representative
                    gap = _clean(r.certified_gap)
                cols["point"].append(int(task.point[j]))
                cols["design"].append(int(task.design[j]))
                cols["computed"].append(bool(j == members[0]))
                for k in DEVICE_KEYS:
                    cols[k].append(p[k])
                cols["region"].append(region)
                cols["K_max"].append(K)
                cols["B"].append(B)
                cols["f0"].append(f0)
                cols["n"].append(n)
                cols["binding"].append(binding)
                cols["certified_gap"].append(gap)
                cols["KT2_m"].append(K * p["T"] ** 2 / p["m"])
                cols["BT_m"].append(B * p["T"] / p["m"])
                cols["f0T"].append(f0 * p["T"])
                cols["bT_m"].append(p["b"] * p["T"] / p["m"])
                cols["td_T"].append(p["td"] / p["T"])
                cols["cT2_mdelta"].append(p["c"] * p["T"] ** 2 / (p["m"] * p["delta"]))
                if c.validate:
                    measured = math.nan
                    if result is not None:
                        if not (math.isfinite(K) and K > 0):
                            row_err = f"validate: no finite positive K_max to measure (got {K})"
                        else:
                            try:
                                measured = _validate_point(
                                    p,
                                    B if math.isfinite(B) else 0.0,
                                    None if math.isnan(f0) else f0,
                                    n,
                                )
                            except Exception as exc:
                                row_err = f"validate: {type(exc).__name__}: {exc}"
                    cols["measured_K_max"].append(measured)
                cols["error"].append(row_err)
    return {
        "index": task.index,
        "rows": cols,
        "compute_s": time.perf_counter() - t0,
        "cpu_s": time.process_time() - cpu0,
        "searches": searches,
        "worker": f"{socket.gethostname()}:{os.getpid()}",
    }


# -- plan -------------------------------------------------------------------------------
def _auto_chunk(n_designs: int, workers: int, compute: ComputeSettings) -> int:
    """Designs per chunk: >= 4 chunks per worker, yet enough work per task.

    A search takes 0.1-15 s of CPU (paper grid to continuous, ``bench_sweep.py``)
    and a Dask task 10-20 ms of scheduling and transfer, so even one design per
    task keeps the overhead near 1 % or below; chunks are capped at about a
    minute of work (64 designs on the paper grid, 8 continuous, 16 when
    validating, which adds a stability ramp per point and region) so an
    interrupted sweep loses little.
    """
    per_worker = math.ceil(n_designs / (4 * max(workers, 1)))
    if compute.validate:
        cap = 16
    else:
        cap = 64 if compute.search == "paper" else 8
    return int(min(max(per_worker, min(4, n_designs)), cap))


def chunk_plan(
    points: dict[str, np.ndarray],
    design: np.ndarray,
    compute: ComputeSettings,
    chunk_designs: int,
) -> list[ChunkTask]:
    """Cut the designs of a sweep into chunk tasks of ``chunk_designs`` designs.

    Parameters
    ----------
    points : dict of numpy.ndarray
        Columns m, b, c, delta, T, td (:meth:`SweepSpec.points`).
    design : numpy.ndarray of int
        Design id of each point (:func:`~hapticrig.sweep.normalized.group_points`).
    compute : ComputeSettings
    chunk_designs : int
        Normalized designs per chunk.

    Returns
    -------
    list of ChunkTask
        In design order; every point is in exactly one task.
    """
    n_designs = int(design.max()) + 1 if design.size else 0
    order = np.argsort(design, kind="stable")
    sorted_design = design[order]
    tasks: list[ChunkTask] = []
    bounds = np.searchsorted(sorted_design, np.arange(0, n_designs + chunk_designs, chunk_designs))
    for k in range(math.ceil(n_designs / chunk_designs)):
        sel = order[bounds[k] : bounds[k + 1]]
        tasks.append(
            ChunkTask(
                k,
                sel,
                design[sel],
                {key: points[key][sel] for key in DEVICE_KEYS},
                compute,
            )
        )
    return tasks


# -- output -----------------------------------------------------------------------------
def _chunk_path(out: Path, index: int) -> Path:
    return out / "chunks" / f"chunk-{index:06d}.parquet"


def _write_chunk(out: Path, result: dict[str, Any]) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    rows = result["rows"]
    arrays = {}
    for name, values in rows.items():
        if name in _FLOAT_COLS:
            arrays[name] = pa.array(values, type=pa.float64())
        elif name in ("point", "design"):
            arrays[name] = pa.array(values, type=pa.int64())
        elif name == "n":
            arrays[name] = pa.array(values, type=pa.int32())
        elif name == "computed":
            arrays[name] = pa.array(values, type=pa.bool_())
        else:
            arrays[name] = pa.array(values, type=pa.string())
    meta = {
        b"hapticrig.sweep": json.dumps(
            {k: result[k] for k in ("index", "compute_s", "cpu_s", "searches", "worker")}
        ).encode()
    }
    table = pa.table(arrays).replace_schema_metadata(meta)
    path = _chunk_path(out, result["index"])
    tmp = path.with_suffix(f".tmp{os.getpid()}")
    pq.write_table(table, tmp)
    os.replace(tmp, path)


def read_results(out: str | os.PathLike[str]):
    """``DIR/results.parquet`` as a pyarrow Table."""
    import pyarrow.parquet as pq

    path = Path(out) / "results.parquet"
    if not path.is_file():
        raise FileNotFoundError(f"no sweep results at '{path}'; run hapticrig sweep --out {out}")
    return pq.read_table(path)


def _merge(out: Path, n_chunks: int) -> tuple[int, list[dict[str, Any]]]:
    import pyarrow as pa
    import pyarrow.compute as pc
    import pyarrow.parquet as pq

    tables = []
    chunk_meta = []
    for k in range(n_chunks):
        p = _chunk_path(out, k)
        if p.is_file():
            t = pq.read_table(p)
            meta = (t.schema.metadata or {}).get(b"hapticrig.sweep")
            if meta:
                chunk_meta.append(json.loads(meta))
            tables.append(t.replace_schema_metadata(None))
    if not tables:
        return 0, chunk_meta
    table = pa.concat_tables(tables)
    idx = pc.sort_indices(table, sort_keys=[("point", "ascending")])
    table = table.take(idx)
    tmp = out / f"results.parquet.tmp{os.getpid()}"
    pq.write_table(table, tmp)
    os.replace(tmp, out / "results.parquet")
    return table.num_rows, chunk_meta


def _versions() -> dict[str, str]:
    import dask
    import distributed
    import pyarrow

    from .. import __version__

    return {
        "hapticrig": __version__,
        "python": platform.python_version(),
        "numpy": np.__version__,
        "dask": dask.__version__,
        "distributed": distributed.__version__,
        "pyarrow": pyarrow.__version__,
    }


def _plan_state(out: Path, spec: SweepSpec, workers_hint: int, n_designs: int) -> dict[str, Any]:
    """The chunking of this output directory: reused on resume, refused for another spec."""
    plan_path = out / "plan.json"
    digest = spec.digest()
    if plan_path.is_file():
        plan = json.loads(plan_path.read_text())
        if plan.get("spec_sha256") != digest:
            raise ValueError(
                f"'{out}' holds a sweep of a different spec (sha256 {plan.get('spec_sha256')}, "
                f"this one {digest}); use another --out, or delete '{out}' to start over"
            )
        return plan
    cd = spec.compute.chunk_designs or _auto_chunk(n_designs, workers_hint, spec.compute)
    plan = {"spec_sha256": digest, "chunk_designs": int(cd)}
    plan_path.write_text(json.dumps(plan, indent=2))
    return plan


# -- the client -------------------------------------------------------------------------
def _open_client(scheduler: str | None, workers: int | None, timeout_s: float):
    import logging

    from distributed import Client, LocalCluster

    if scheduler is not None:
        try:
            client = Client(scheduler, timeout=timeout_s)
        except OSError as exc:
            raise ValueError(
                f"cannot reach the Dask scheduler at {scheduler!r} ({exc}); start one with "
                "`dask scheduler` and workers with `dask worker ADDRESS`, or leave out "
                "--scheduler for a local cluster"
            ) from None
        client.wait_for_workers(1, timeout=timeout_s)
        return client, None
    n = workers or os.cpu_count() or 1
    cluster = LocalCluster(
        n_workers=n,
        threads_per_worker=1,
        processes=True,
        dashboard_address=None,
        silence_logs=logging.ERROR,
    )
    return Client(cluster), cluster


def run_sweep(
    spec: SweepSpec,
    out: str | os.PathLike[str],
    *,
    scheduler: str | None = None,
    workers: int | None = None,
    progress: bool = True,
    atlas: bool = True,
    target: float | None = None,
    timeout_s: float = 60.0,
    on_chunk: Callable[[dict[str, Any]], None] | None = None,
) -> SweepSummary:
    """Run a sweep on a Dask cluster and write its results.

    Parameters
    ----------
    spec : SweepSpec
    out : path-like
        Output directory (created); a rerun with the same directory resumes.
    scheduler : str, optional
        Address of a running scheduler, ``tcp://HOST:8786``; None starts a local
        cluster of processes.
    workers : int, optional
        Workers of the local cluster (default: the machine's cores); ignored with
        ``scheduler``.
    progress : bool
        Draw a progress bar on stderr.
    atlas : bool
        Draw the atlas plots into ``DIR/atlas``.
    target : float, optional
        Stiffness [N/m] drawn as a thick contour in the atlas.
    timeout_s : float
        How long to wait for the scheduler and its first worker [s].
    on_chunk : callable, optional
        Called with each chunk's result after it is written (tests, progress).

    Returns
    -------
    SweepSummary

    Raises
    ------
    ValueError
        ``workers`` < 1, an unreachable scheduler, or an output directory holding
        another spec's sweep.
    """
    from ..progress import Progress

    if workers is not None and workers < 1:
        raise ValueError(f"--workers must be at least 1, got {workers}")
    t_start = time.perf_counter()
    out = Path(out)
    (out / "chunks").mkdir(parents=True, exist_ok=True)
    digest = spec.digest()
    points = spec.points()
    design = group_points(points, spec.compute)
    n_designs = int(design.max()) + 1
    plan = _plan_state(out, spec, workers or os.cpu_count() or 1, n_designs)
    tasks = chunk_plan(points, design, spec.compute, plan["chunk_designs"])
    done = {t.index for t in tasks if _chunk_path(out, t.index).is_file()}
    todo = [t for t in tasks if t.index not in done]
    failures: list[dict[str, Any]] = []
    chunk_errors: list[dict[str, Any]] = []
    run_meta: list[dict[str, Any]] = []
    n_workers = 0
    addresses: list[str] = []
    t_cluster = 0.0
    t_compute0 = time.perf_counter()
    if todo:
        from distributed import as_completed

        client, cluster = _open_client(scheduler, workers, timeout_s)
        try:
            t_cluster = time.perf_counter() - t_start
            info = client.scheduler_info()
            addresses = sorted(info.get("workers", {}))
            n_workers = len(addresses)
            t_compute0 = time.perf_counter()
            keys = [f"hapticrig-sweep-{digest[:12]}-{t.index:06d}" for t in todo]
            futures = client.map(compute_chunk, todo, key=keys, pure=False)
            index_of = {f.key: t.index for f, t in zip(futures, todo, strict=True)}
            npts = {t.index: int(t.point.size) for t in todo}
            with Progress("sweep: points", total=int(design.size), enabled=progress) as bar:
                bar.advance(int(design.size) - sum(npts.values()), note="resumed")
                for fut in as_completed(futures):
                    idx = index_of[fut.key]
                    try:
                        res = fut.result()
                    except Exception as exc:  # a lost worker or a bug: the chunk is redone later
                        chunk_errors.append({"chunk": idx, "error": f"{type(exc).__name__}: {exc}"})
                        bar.advance(npts[idx], note=f"chunk {idx} failed")
                        continue
                    _write_chunk(out, res)
                    run_meta.append(
                        {k: res[k] for k in ("index", "compute_s", "cpu_s", "searches", "worker")}
                    )
                    if on_chunk is not None:
                        on_chunk(res)
                    bar.advance(npts[idx])
        finally:
            client.close()
            if cluster is not None:
                cluster.close()
    t_compute = time.perf_counter() - t_compute0
    n_rows, all_meta = _merge(out, len(tasks))
    table = None
    if n_rows:
        import pyarrow.compute as pc

        table = read_results(out)
        bad = table.filter(pc.is_valid(table.column("error")))
        failures = bad.select(["point", "region", "error"]).to_pylist()
    if atlas and table is not None:
        from .atlas import plot_atlas

        plot_atlas(spec, table, out / "atlas", target=target)
    wall = time.perf_counter() - t_start
    compute_sum = sum(m["compute_s"] for m in run_meta)
    searches = sum(m["searches"] for m in all_meta)
    summary = {
        "schema": "hapticrig.sweep/1",
        "spec": spec.source,
        "spec_sha256": digest,
        "versions": _versions(),
        "scheduler": scheduler or "local",
        "workers": n_workers,
        "worker_addresses": addresses,
        "points": int(design.size),
        "designs": n_designs,
        "dedup": {
            "points": int(design.size),
            "searches_needed": n_designs,
            "searches_saved": int(design.size) - n_designs,
            "saved_fraction": 1.0 - n_designs / design.size,
            "ranges": spec.compute.ranges,
        },
        "searches_done_total": searches,
        "chunks": {
            "total": len(tasks),
            "chunk_designs": plan["chunk_designs"],
            "skipped_done": len(done),
            "run": len(run_meta),
            "failed": chunk_errors,
            "missing": [t.index for t in tasks if not _chunk_path(out, t.index).is_file()],
        },
        "timings": {
            "wall_s": wall,
            "cluster_start_s": t_cluster,
            "compute_wall_s": t_compute,
            "task_compute_sum_s": compute_sum,
            "task_compute_mean_s": compute_sum / len(run_meta) if run_meta else None,
            "task_cpu_sum_s": sum(m["cpu_s"] for m in run_meta),
            # (workers x wall - time inside tasks) per chunk: scheduling, transfers, the
            # client's parquet writes and the idle tail; bench_sweep.py separates them
            "overhead_per_chunk_s": (
                max(0.0, t_compute * n_workers - compute_sum) / len(run_meta) if run_meta else None
            ),
            # busy fraction of the workers while chunks ran; 1 - it bounds the
            # scheduling overhead from above (it also counts the tail's idle workers)
            "worker_busy_fraction": (
                compute_sum / (t_compute * n_workers) if run_meta and n_workers else None
            ),
            "per_chunk": run_meta,
        },
        "rows": n_rows,
        "failures": failures[:1000],
        "n_failures": len(failures),
    }
    previous = []
    if (out / "sweep.json").is_file():  # a resumed sweep keeps the record of earlier runs
        try:
            old = json.loads((out / "sweep.json").read_text())
            earlier = {k: v for k, v in old.get("timings", {}).items() if k != "per_chunk"}
            earlier.update(
                workers=old.get("workers"),
                scheduler=old.get("scheduler"),
                chunks_run=old.get("chunks", {}).get("run"),
            )
            previous = [*old.get("previous_runs", []), earlier]
        except (json.JSONDecodeError, AttributeError):
            previous = []
    summary["previous_runs"] = previous
    tmp = out / f"sweep.json.tmp{os.getpid()}"
    tmp.write_text(json.dumps(summary, indent=2, default=_json_default))
    os.replace(tmp, out / "sweep.json")
    return SweepSummary(
        out=out,
        n_points=int(design.size),
        n_designs=n_designs,
        n_chunks=len(tasks),
        chunks_run=len(run_meta),
        chunks_skipped=len(done),
        chunks_failed=len(chunk_errors),
        n_failed_rows=len(failures),
        wall_s=wall,
        workers=n_workers,
    )


def _json_default(x: Any) -> Any:
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    return repr(x)
