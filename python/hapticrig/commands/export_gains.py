"""``hapticrig export-gains``: write the safe-gains envelope the real-time loop enforces."""

from __future__ import annotations

import argparse
from pathlib import Path

from ..analysis.regions import REGION_NAMES
from ..gains_formats import FORMATS, framework_limits, write_gains
from ..jsonsafe import dumps

__all__ = ["register"]

EPILOG = """examples:
  # B1 envelope of an identified model, 80 % of the predicted limits
  hapticrig export-gains --model calibration/phantom/model.json --region B1 --out gains.json
  # the shipped Phantom with the 5 ms delay of Fig. 20 added in software
  hapticrig export-gains --model phantom --td 0.005 --region B1 --margin 0.7 --out gains.json
  # limits that hold with probability 0.99 over the identified model's uncertainty
  hapticrig export-gains --model calibration/rig/model.json --confidence 0.99 --out gains.json
  # the model a simulated device reports (so `hapticrig run --gains` accepts that device)
  hapticrig export-gains --model "sim://phantom?td=0.005" --region B2 --out gains.json
  # the same limits for CHAI3D (C++ snippet) and ROS 2 / ros2_control (parameter file)
  hapticrig export-gains --model phantom --region B1 --format chai3d --out hapticrig_gains.h
  hapticrig export-gains --model phantom --region B1 --format ros2 --out hapticrig_gains.yaml
  # then the loop refuses gains outside it unless --unsafe:
  hapticrig run --device "sim://phantom?td=0.005" --gains gains.json --K 400 --B 5.26 \\
      --f0 60 --n 2 --clock lockstep
"""


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "export-gains",
        help="export the safe-gains envelope (gains.json) of a region for a model",
        description=(
            "Predict, for a device model, the largest stiffness K allowed in a region "
            "(A1..B4: uncoupled stable (21) and the quantization condition of the region) "
            "over cells of (n, f0, B), apply a margin and write the envelope file the "
            "real-time loop enforces (`hapticrig run --gains`). The file records the model, "
            "its hash, the predicted limits, the margin, the recommended (stiffest) gains "
            "and provenance."
        ),
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "--model",
        required=True,
        metavar="FILE|NAME|URI",
        help="model file, shipped name (phantom, example) or sim:// URI",
    )
    p.add_argument("--region", default="B1", help="region to export, A1..B4 (default B1)")
    p.add_argument(
        "--margin",
        type=float,
        default=0.8,
        action=_ExplicitMargin,
        help="fraction of the predicted limit allowed, in (0, 1] (default 0.8; with "
        "--confidence the fraction of the confident limit, default 1: the probability is "
        "the safety factor)",
    )
    p.add_argument(
        "--confidence",
        type=float,
        default=None,
        metavar="P",
        help="build on the limits that hold with probability P in (0, 1) over the model's "
        "uncertainty (e.g. 0.99; the model must record its uncertainty)",
    )
    p.add_argument(
        "--uncertainty-method",
        choices=("ellipsoid", "sampling"),
        default="ellipsoid",
        help="method of the --confidence limits (default ellipsoid; sampling is slow)",
    )
    p.add_argument("--td", type=float, default=None, help="override the model's delay [s]")
    p.add_argument(
        "--orders", type=int, nargs="+", default=[1, 2, 3], help="filter orders (default 1 2 3)"
    )
    p.add_argument("--out", required=True, help="file to write (gains.json, gains.h, gains.yaml)")
    p.add_argument(
        "--format",
        choices=FORMATS,
        default=None,
        help="json: the envelope `hapticrig run --gains` enforces; chai3d: a C++ "
        "snippet setting m_specifications.m_maxLinearStiffness/m_maxLinearDamping; ros2: a "
        "ROS 2 parameter file (ros2_control joint_limits + the envelope's limits); default: "
        "from --out's suffix (.h/.hpp chai3d, .yaml/.yml ros2, anything else json)",
    )
    p.add_argument("--json", action="store_true", help="print the recommended gains as JSON")
    p.set_defaults(func=_run)


class _ExplicitMargin(argparse.Action):
    """Stores --margin and remembers that it was given (its default depends on --confidence)."""

    def __call__(self, parser, namespace, values, option_string=None) -> None:  # noqa: ANN001
        setattr(namespace, self.dest, values)
        namespace.margin_given = True


def _load(spec: str, td: float | None):
    from .._core import DeviceModel
    from ..device import DeviceSpec

    # a model file, a shipped name, or a device URI (a simulated device's own model,
    # or the one named by its '#model=' fragment)
    model = DeviceSpec.parse(spec).model()
    if td is not None:
        if not td >= 0:
            raise ValueError(f"--td must be >= 0 s, got {td}")
        d = model.to_dict()
        d["td_s"] = td
        model = DeviceModel.from_dict(d, source="--td override")
    return model


_SUFFIX_FORMATS = {
    ".h": "chai3d",
    ".hpp": "chai3d",
    ".hh": "chai3d",
    ".yaml": "ros2",
    ".yml": "ros2",
}


def _format_of(out: str) -> str:
    """The --format an output file's suffix implies (json unless .h/.hpp/.hh or .yaml/.yml)."""
    return _SUFFIX_FORMATS.get(Path(out).suffix.lower(), "json")


def _run(args: argparse.Namespace) -> int:
    from ..envelope_export import export_region_envelope

    region = args.region.upper()
    if region not in REGION_NAMES or region.startswith("C"):
        raise ValueError(
            f"--region {args.region!r} is not exportable; choose one of "
            f"{', '.join(r for r in REGION_NAMES if not r.startswith('C'))}"
        )
    from ..analysis.uncertainty import check_confidence

    if args.confidence is not None:
        check_confidence(args.confidence)
    if args.confidence is not None and not getattr(args, "margin_given", False):
        args.margin = 1.0
    if not 0 < args.margin <= 1:
        raise ValueError(f"--margin must be in (0, 1], got {args.margin}; e.g. --margin 0.8")
    model = _load(args.model, args.td)
    if args.confidence is not None:
        import sys

        from ..analysis.uncertainty import uncertainty_warning

        warning = uncertainty_warning(model)
        if warning:
            print(f"warning: {warning}", file=sys.stderr)
    # an identified model file is recorded with its hash (run --gains refuses another
    # or a re-identified file); not when --td changed the model
    model_file = args.model if args.td is None and Path(args.model).is_file() else None
    env = export_region_envelope(
        model,
        region,
        margin=args.margin,
        orders=args.orders,
        provenance={"model_source": args.model},
        model_file=model_file,
        confidence=args.confidence,
        uncertainty_method=args.uncertainty_method,
    )
    basis = (
        f"margin {args.margin:g}"
        if args.confidence is None
        else f"confidence {args.confidence:g} ({args.uncertainty_method}), margin {args.margin:g}"
    )
    fmt = args.format or _format_of(args.out)
    write_gains(env, args.out, fmt)
    rec = env["recommended"]
    if args.json:
        print(dumps(rec, indent=2))
    elif fmt != "json":
        lim = framework_limits(env)
        print(
            f"wrote {args.out} ({fmt}): K <= {lim.K_max_N_per_m:.4g} N/m with "
            f"B <= {lim.B_max_Ns_per_m:.4g} Ns/m, filter n = {lim.n}, f0 = {lim.f0_Hz:.4g} Hz "
            f"(region {region}, {basis}, model {env['model_hash'][:19]})"
        )
    else:
        print(
            f"wrote {args.out}: {len(env['regions'])} regions of {region}, {basis}, "
            f"model {env['model_hash'][:19]}"
        )
        print(
            f"recommended: K = {rec['K_N_per_m']:.4g} N/m, B = {rec['B_Ns_per_m']:.4g} Ns/m, "
            f"f0 = {rec['f0_Hz']:.4g} Hz, n = {rec['n']} (stiffest {region}: "
            f"{rec['stiffest_K_N_per_m']:.4g} N/m, bound by {rec['binding']})"
            + (f", stable with probability {rec['probability']:g}" if "probability" in rec else "")
        )
    return 0
