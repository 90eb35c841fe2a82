"""``hapticrig sweep``: a design atlas over device parameters, run on Dask."""

from __future__ import annotations

import argparse
from pathlib import Path

__all__ = ["register"]

EPILOG = """examples:
  hapticrig sweep design.toml --out atlas-run        (local Dask cluster, a worker per core)
  hapticrig sweep design.toml --out atlas-run --workers 2
  hapticrig sweep design.toml --out atlas-run --scheduler tcp://HOST:8786
  hapticrig sweep design.toml --out atlas-run --target 3000  (draw the 3000 N/m contour)

Rerunning with the same --out resumes: finished chunks are kept, the rest are run.
The spec (TOML), every key a value, a list or {start, stop, num, log = true|false}:

  [device]                  # m [kg], b [Ns/m], c [N], delta [m], T [s], td [s]
  m = 0.25
  b = [0.2, 0.5, 1.0]
  c = 0.1
  delta = {start = 1e-6, stop = 1e-4, num = 20, log = true}
  T = [1e-3, 5e-4, 2.5e-4]
  td = [0.0, 1e-3, 3e-3]
  [normalized]              # optional, instead of b, td, c: bT_m, td_T, cT2_mdelta
  [compute]
  regions = ["A1", "B1", "B2"]
  search = "continuous"     # or "paper" (the Table I grid)
  validate = false          # true: measure the uncoupled boundary at each optimum (sim)
  # orders = [1, 2, 3, 4]; B_range = [0, 20]; f0_range = [10, 500];
  # ranges = "physical" | "scaled"; chunk_designs = N

Writes DIR/results.parquet, DIR/sweep.json, DIR/atlas/K_max_<region>.png and
DIR/chunks/ (one parquet file per finished chunk).
"""


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "sweep",
        help="stiffest gains over a product of device parameters, on Dask (design atlas)",
        description=(
            "Sweep device parameters (and their normalized groups) and find the stiffest "
            "gains per region at every design point with the search `hapticrig limits` "
            "uses, optionally validated on the simulator. Runs on a local Dask cluster, or "
            "on a running one given by --scheduler."
        ),
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("spec", type=Path, metavar="SPEC.toml", help="sweep specification")
    p.add_argument("--out", type=Path, required=True, metavar="DIR", help="output directory")
    p.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="running Dask scheduler, e.g. tcp://HOST:8786 (default: a local cluster)",
    )
    p.add_argument(
        "--workers",
        type=int,
        default=None,
        metavar="N",
        help="workers of the local cluster (default: the number of cores)",
    )
    p.add_argument(
        "--target",
        type=float,
        default=None,
        metavar="K",
        help="stiffness [N/m] drawn as a thick contour in the atlas",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from ..sweep import load_spec, run_sweep

    if args.workers is not None and args.scheduler is not None:
        raise ValueError(
            "--workers sizes the local cluster; with --scheduler the cluster's own "
            "workers are used: give one of them"
        )
    if args.target is not None and not args.target > 0:
        raise ValueError(f"--target must be a positive stiffness in N/m, got {args.target}")
    spec = load_spec(args.spec)
    s = run_sweep(
        spec,
        args.out,
        scheduler=args.scheduler,
        workers=args.workers,
        progress=not args.no_progress,
        target=args.target,
    )
    saved = 1.0 - s.n_designs / s.n_points
    print(
        f"sweep: {s.n_points} points, {s.n_designs} normalized designs searched "
        f"({100 * saved:.1f} % saved by the scaling), {s.chunks_run} chunks run, "
        f"{s.chunks_skipped} resumed, {s.chunks_failed} failed, {s.n_failed_rows} rows "
        f"with errors, {s.workers} workers, {s.wall_s:.1f} s"
    )
    print(s.out / "results.parquet")
    return 0 if s.chunks_failed == 0 else 1
