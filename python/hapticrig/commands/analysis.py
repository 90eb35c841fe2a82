"""``hapticrig classify``, ``hapticrig limits`` and ``hapticrig plot-regions``:
the stability and quantization-error analysis of a device model."""

from __future__ import annotations

import argparse
import csv
import io
import json
import math
import sys
from pathlib import Path
from typing import Any

from .._core import DeviceModel
from ._device_args import add_model_arguments, model_from_args

__all__ = ["register"]

_CLASSIFY_EPILOG = """examples:
  hapticrig classify --device example --K 1000 --B 5.26 --f0 50 --n 3
  hapticrig classify --device phantom --K 300 --B 0.2 --f0 30 --n 1 --json
  hapticrig classify --m 0.25 --b 0.5 --c 0.1 --delta 5e-5 --T 1e-3 --td 3e-3 --K 500 --B 0
  hapticrig classify --device example --batch sweep.csv      (one JSON object per line)

A --batch file is CSV with a header or JSON lines, with the fields
m, b, c, delta, T, td, K, B, f0, n; device fields left out come from --device.
f0 empty (or n = 0) means no velocity filter.
"""

_LIMITS_EPILOG = """examples:
  hapticrig limits --device example --grid paper          (Table I, node for node)
  hapticrig limits --device example --regions A1,B1,B2,B2-eq52 --json
  hapticrig limits --device phantom --orders 1-2 --B-range 0 5 --f0-range 5 200

Region B2 uses Table I's reading of Inequality (52), c > |Q(-1)| delta; B2-eq52
uses the derivation's c > |Q(-1)| delta/2. Without --grid the search is global and
continuous in B and f0 (branch and bound, seeded by the paper-resolution grid over
the ranges); each region reports the relative gap it proved ("certified_gap").
"""

_PLOT_EPILOG = """examples:
  hapticrig plot-regions --device example --out regions.png         (Fig. 7 envelopes)
  hapticrig plot-regions --device phantom --f0 30 --n 1 --out kb.png (boundaries, one filter)
"""

_BATCH_FIELDS = ("m", "b", "c", "delta", "T", "td", "K", "B", "f0", "n")


def register(sub: argparse._SubParsersAction) -> None:
    fmt = argparse.RawDescriptionHelpFormatter
    p = sub.add_parser(
        "classify",
        help="stability region A/B/C and quantization region 1-4 of K, B, f0, n",
        description="Classify a virtual spring-damper configuration for a device: "
        "sampled-data passivity (13), uncoupled stability (21), quantization-error "
        "passivity (44), malicious-touch (52) and uncoupled (53) limit cycles.",
        epilog=_CLASSIFY_EPILOG,
        formatter_class=fmt,
    )
    add_model_arguments(p)
    p.add_argument("--K", type=float, help="virtual stiffness K [N/m]")
    p.add_argument("--B", type=float, default=0.0, help="virtual damping B [Ns/m] (default 0)")
    p.add_argument("--f0", type=float, default=None, help="low-pass cut-off f0 [Hz]")
    p.add_argument(
        "--n", type=int, default=None, help="filter order (0 = none; default 1 with --f0)"
    )
    p.add_argument(
        "--baf-convention",
        choices=("abs", "table1", "printed"),
        default="abs",
        help="reading of (52)/(53): abs = c > |Q(-1)| delta/2 (default), table1 = "
        "c > |Q(-1)| delta, printed = signed Q(-1) as printed",
    )
    p.add_argument("--batch", type=Path, help="CSV or JSON-lines file of configurations")
    _add_confidence_arguments(
        p,
        "also say whether K is inside its region with probability P over the model's "
        "uncertainty (K <= the region's confident limit at B, f0, n)",
    )
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=_classify)

    p = sub.add_parser(
        "limits",
        help="stiffest stable, quantization-noise-free rendering per region (Table I)",
        description="Search B, f0 and n for the largest K in each intersection region.",
        epilog=_LIMITS_EPILOG,
        formatter_class=fmt,
    )
    add_model_arguments(p)
    p.add_argument("--regions", default="A1,B1,B2", help="comma list (default A1,B1,B2)")
    p.add_argument("--orders", default="1-4", help="filter orders, e.g. 1-4 or 1,3 (default 1-4)")
    p.add_argument("--grid", choices=("paper",), default=None, help="grid as the paper did")
    p.add_argument(
        "--B-range",
        nargs=2,
        type=float,
        default=(0.0, 20.0),
        metavar=("LO", "HI"),
        help="continuous search range of B [Ns/m] (default 0 20)",
    )
    p.add_argument(
        "--f0-range",
        nargs=2,
        type=float,
        default=None,
        metavar=("LO", "HI"),
        help="continuous search range of f0 [Hz] (default 1 Hz to Nyquist 1/(2T))",
    )
    _add_confidence_arguments(
        p,
        "also report per region K_max_confident, the limit at the optimum's B, f0, n "
        "that holds with probability P over the model's uncertainty",
    )
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=_limits)

    p = sub.add_parser(
        "plot-regions",
        help="write the K-B region plot of a device as PNG",
        description="Plot the region envelopes over the filter grid (Fig. 7), or, with "
        "--f0/--n, every boundary curve of one filter (Figs. 9, 13, 17, 18).",
        epilog=_PLOT_EPILOG,
        formatter_class=fmt,
    )
    add_model_arguments(p)
    p.add_argument("--out", type=Path, required=True, help="output PNG file")
    p.add_argument("--f0", type=float, default=None, help="one filter: cut-off [Hz]")
    p.add_argument("--n", type=int, default=None, help="one filter: order")
    p.add_argument("--regions", default="A1,B1,B2", help="envelope regions (default A1,B1,B2)")
    p.add_argument("--B-max", type=float, default=20.0, help="largest B plotted [Ns/m]")
    p.add_argument("--points", type=int, default=20, help="number of B values (default 20)")
    p.set_defaults(func=_plot)


# -- confidence (issue #13) -------------------------------------------------------------------
def _add_confidence_arguments(p: argparse.ArgumentParser, what: str) -> None:
    p.add_argument(
        "--confidence",
        type=float,
        default=None,
        metavar="P",
        help=f"probability P in (0, 1), e.g. 0.99: {what}",
    )
    p.add_argument(
        "--uncertainty-method",
        choices=("ellipsoid", "sampling"),
        default="ellipsoid",
        help="ellipsoid: worst case over the P-confidence ellipsoid of the parameters "
        "(default); sampling: Wilks order statistic of draws",
    )
    p.add_argument(
        "--draws",
        type=int,
        default=None,
        help="draws of --uncertainty-method sampling (default: fewest for P, 299 at 0.99)",
    )


def _confident(
    args: argparse.Namespace, model: DeviceModel, region: str, B: float, f0: float | None, n: int
) -> Any:
    from ..analysis.region_limits import region_k_limit
    from ..analysis.uncertainty import confident_k_max

    def k_limit(m: Any, B_: float, f0_: float, n_: int) -> float:
        return region_k_limit(m, B_, f0_ if n_ else None, n_, region)

    return confident_k_max(
        k_limit,
        model,
        B,
        f0 if f0 is not None else 0.0,
        n,
        confidence=args.confidence,
        method=args.uncertainty_method,
        draws=args.draws,
    )


def _check_confidence_args(args: argparse.Namespace) -> None:
    if args.confidence is not None:
        # only then: the uncertainty module imports scipy.stats (0.8 s)
        from ..analysis.uncertainty import check_confidence

        check_confidence(args.confidence)
    if args.draws is not None and args.draws < 1:
        raise ValueError(f"--draws must be a positive number of draws, got {args.draws}")


# -- classify ---------------------------------------------------------------------------------
def _filter_args(f0: float | None, n: int | None) -> tuple[float | None, int]:
    if n is None:
        n = 1 if f0 is not None else 0
    return (f0 if n != 0 else None), n


def _classify(args: argparse.Namespace) -> int:
    from ..analysis import classify

    _check_confidence_args(args)
    model = model_from_args(args)
    if args.batch is not None:
        if args.confidence is not None:
            raise ValueError("--confidence works on one configuration; drop --batch or it")
        return _classify_batch(args, model)
    if args.K is None:
        raise ValueError("--K is required (virtual stiffness in N/m), or give --batch FILE")
    f0, n = _filter_args(args.f0, args.n)
    res = classify(model, args.K, args.B, f0, n, baf_convention=args.baf_convention)
    d = {"K": args.K, "B": args.B, "f0": f0, "n": n, **res.to_dict()}
    if args.confidence is not None:
        d.update(_classify_confident(args, model, res, f0, n))
    if args.json:
        print(json.dumps(d, indent=2))
    else:
        print(
            f"device {model.name or '(flags)'}: m={model.m} kg b={model.b} Ns/m c={model.c} N "
            f"delta={model.delta} m T={model.T} s td={model.td} s"
        )
        width = max(len(k) for k in d)
        for key, val in d.items():
            print(f"  {key:<{width}}  {_fmt(val)}")
    return 0


def _classify_confident(
    args: argparse.Namespace, model: DeviceModel, res: Any, f0: float | None, n: int
) -> dict[str, Any]:
    """Whether K is inside its (nominal) region with probability P over the uncertainty."""
    region = f"{res.stability_region}{res.quantization_region}"
    out: dict[str, Any] = {"confidence": args.confidence, "confident_region": region}
    if res.stability_region == "C":
        out.update(
            {"inside_with_confidence": False, "K_max_confident": 0.0, "uncertainty_method": None}
        )
        return out
    lim = _confident(args, model, region, args.B, f0, n)
    out.update(
        {
            "inside_with_confidence": bool(args.K <= lim.K_confident),
            "K_max_confident": lim.K_confident,
            "uncertainty_method": {"name": lim.method, **lim.detail},
        }
    )
    return out


def _fmt(val: Any) -> str:
    if isinstance(val, float):
        return f"{val:.6g}"
    return "-" if val is None else str(val)


def _rows(path: Path) -> list[dict[str, Any]]:
    text = path.read_text()
    stripped = text.lstrip()
    rows: list[dict[str, Any]] = []
    if stripped.startswith("{"):
        for i, line in enumerate(text.splitlines(), 1):
            if line.strip():
                try:
                    rows.append(json.loads(line))
                except json.JSONDecodeError as exc:
                    raise ValueError(f"{path}:{i}: not a JSON object: {exc}") from None
        return rows
    reader = csv.DictReader(io.StringIO(text))
    for row in reader:
        rows.append({k.strip(): (v.strip() if isinstance(v, str) else v) for k, v in row.items()})
    return rows


def _num(row: dict[str, Any], key: str, where: str) -> float | None:
    val = row.get(key)
    if val is None or val == "" or (isinstance(val, str) and val.lower() in ("none", "null")):
        return None
    try:
        return float(val)
    except (TypeError, ValueError):
        raise ValueError(f"{where}: field {key!r} must be a number, got {val!r}") from None


def _classify_batch(args: argparse.Namespace, base: DeviceModel) -> int:
    import numpy as np

    from ..analysis.batch import classify_many

    rows = _rows(args.batch)
    unknown = sorted({k for r in rows for k in r} - set(_BATCH_FIELDS))
    if unknown:
        raise ValueError(f"{args.batch}: unknown fields {unknown}; expected {list(_BATCH_FIELDS)}")
    models: dict[tuple, DeviceModel] = {}
    groups: dict[tuple, list[int]] = {}
    parsed: list[tuple[dict[str, float], float, float, float | None, int]] = []
    for i, row in enumerate(rows, 1):
        where = f"{args.batch}: row {i}"
        dev = {}
        for key in ("m", "b", "c", "delta", "T", "td"):
            val = _num(row, key, where)
            dev[key] = getattr(base, key) if val is None else val
        key = tuple(dev.values())
        if key not in models:
            try:
                models[key] = DeviceModel(name="batch", **dev)
            except ValueError as exc:
                raise ValueError(f"{where}: {exc}") from None
        K = _num(row, "K", where)
        if K is None:
            raise ValueError(f"{where}: field 'K' (virtual stiffness, N/m) is required")
        B = _num(row, "B", where) or 0.0
        nval = _num(row, "n", where)
        if nval is not None and nval != int(nval):
            raise ValueError(f"{where}: filter order n must be an integer, got {nval}")
        f0, n = _filter_args(_num(row, "f0", where), None if nval is None else int(nval))
        groups.setdefault(key, []).append(i - 1)
        parsed.append((dev, K, B, f0, n))
    records: list[str | None] = [None] * len(rows)
    for key, members in groups.items():
        Ks = np.array([parsed[j][1] for j in members])
        Bs = np.array([parsed[j][2] for j in members])
        fs = np.array([np.nan if parsed[j][3] is None else parsed[j][3] for j in members])
        ns = np.array([parsed[j][4] for j in members])
        labels = [f"{args.batch}: row {j + 1}" for j in members]
        res = classify_many(
            models[key], Ks, Bs, fs, ns, baf_convention=args.baf_convention, labels=labels
        )
        for r, j in enumerate(members):
            dev, K, B, f0, n = parsed[j]
            records[j] = json.dumps({**dev, "K": K, "B": B, "f0": f0, "n": n, **res.row(r)})
    out = sys.stdout
    for rec in records:
        out.write(f"{rec}\n")
    return 0


# -- limits -----------------------------------------------------------------------------------
def _orders(text: str) -> list[int]:
    out: list[int] = []
    for part in text.split(","):
        part = part.strip()
        if not part:
            continue
        try:
            if "-" in part:
                lo, hi = (int(x) for x in part.split("-", 1))
                out.extend(range(lo, hi + 1))
            else:
                out.append(int(part))
        except ValueError:
            raise ValueError(f"--orders must look like 1-4 or 1,3, got {text!r}") from None
    if not out or min(out) < 1:
        raise ValueError(f"--orders must name filter orders >= 1, got {text!r}")
    return sorted(set(out))


def _limits(args: argparse.Namespace) -> int:
    import time

    from ..analysis import stiffest

    _check_confidence_args(args)
    model = model_from_args(args)
    regions = [r.strip() for r in args.regions.split(",") if r.strip()]
    res = stiffest(
        model,
        regions=regions,
        orders=_orders(args.orders),
        grid=args.grid,
        B_range=tuple(args.B_range),
        f0_range=None if args.f0_range is None else tuple(args.f0_range),
    )
    d = res.to_dict()
    d["device"] = model.to_dict()
    if args.confidence is not None:
        from ..analysis.uncertainty import uncertainty_warning

        warning = uncertainty_warning(model)
        if warning:
            print(f"warning: {warning}", file=sys.stderr)
        t0 = time.perf_counter()
        for name, r in res.regions.items():
            rd = d["regions"][name]
            if not (math.isfinite(r.K_max) and r.K_max > 0 and math.isfinite(r.B)):
                rd["K_max_confident"] = 0.0 if r.K_max == 0 else None
                continue
            lim = _confident(args, model, name, float(r.B), r.f0, int(r.n or 0))
            rd["K_max_confident"] = lim.K_confident
            rd["K_max_confident_detail"] = lim.detail
        d["confidence"] = args.confidence
        d["uncertainty_method"] = {
            "name": args.uncertainty_method,
            "doc": "hapticrig.analysis.uncertainty",
            "parameters_source": _uncertainty_source(model),
        }
        d["confidence_elapsed_s"] = time.perf_counter() - t0
    if args.json:
        print(json.dumps(d, indent=2))
        return 0
    print(
        f"device {model.name or '(flags)'}: m={model.m} kg b={model.b} Ns/m c={model.c} N "
        f"delta={model.delta} m T={model.T} s td={model.td} s"
    )
    print(f"search: {res.mode}, {res.elapsed_s:.3f} s")
    print(
        f"  {'region':<9}{'K_max N/m':>12}{'B Ns/m':>10}{'w0 rad/s':>10}{'n':>4}{'gap':>9}  binding"
    )
    for name, r in res.regions.items():
        k = "inf" if math.isinf(r.K_max) else f"{r.K_max:.1f}"
        w0 = "-" if r.w0 is None else f"{r.w0:.0f}"
        n = "-" if r.n is None else str(r.n)
        b = "-" if not math.isfinite(r.B) else f"{r.B:.2f}"
        gap = "-" if r.certified_gap is None else f"{r.certified_gap:.1e}"
        conf = ""
        if args.confidence is not None:
            kc = d["regions"][name].get("K_max_confident")
            conf = f"  K_max at P = {args.confidence:g}: " + ("-" if kc is None else f"{kc:.1f}")
        print(f"  {name:<9}{k:>12}{b:>10}{w0:>10}{n:>4}{gap:>9}  {r.binding}{conf}")
    if args.confidence is not None:
        print(
            f"confident limits: {args.uncertainty_method} over the model's uncertainty "
            f"({_uncertainty_source(model)}), {d['confidence_elapsed_s']:.3f} s"
        )
    return 0


def _uncertainty_source(model: DeviceModel) -> str:
    from ..analysis.uncertainty import parameter_uncertainty

    return parameter_uncertainty(model).source


# -- plot -------------------------------------------------------------------------------------
def _plot(args: argparse.Namespace) -> int:
    import numpy as np

    from ..analysis import boundary_curves, plot_boundaries, plot_region_envelope, region_envelope

    model = model_from_args(args)
    if args.points < 2:
        raise ValueError(f"--points must be at least 2, got {args.points}")
    if not args.B_max > 0:
        raise ValueError(f"--B-max must be positive, got {args.B_max} Ns/m")
    Bs = np.linspace(0.0, args.B_max, args.points)
    if args.f0 is not None or args.n is not None:
        f0, n = _filter_args(args.f0, args.n)
        curves = boundary_curves(model, f0, n, Bs)
        out = plot_boundaries(curves, args.out, title=f"{model.name}: K-B boundaries")
    else:
        regions = [r.strip() for r in args.regions.split(",") if r.strip()]
        env = region_envelope(model, regions, Bs)
        out = plot_region_envelope(env, args.out, title=f"{model.name}: largest K per region")
    print(f"wrote {out}")
    return 0
