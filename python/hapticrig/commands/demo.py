"""``hapticrig demo``: identify the simulated Phantom, predict, validate, export, report."""

from __future__ import annotations

import argparse
import sys

__all__ = ["register"]

EPILOG = """examples:
  hapticrig demo                       # everything, into ./hapticrig-demo
  hapticrig demo --out /tmp/demo --quick
  hapticrig report --out /tmp/demo/report --results /tmp/demo/results.json   # regenerate

Ctrl-C stops the current step: the simulated force goes to zero, results.json
keeps what was measured (its "status" names the step) and a partial report is
written. exit status: 0 done, 2 bad arguments, 130 interrupted.
"""


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "demo",
        help="the three jobs end to end on the simulated Phantom, ending with a report",
        description=(
            "Identify the simulated Phantom (sim://phantom, Table IV truth) from a few "
            "trials, predict its regions and stiffest gains from the identified model, "
            "validate them on the simulated device (Fig. 20 stability ramps with td = 5 ms, "
            "Fig. 21 limit cycles with a 1.5 mm quantizer), export the B1 gains, run them "
            "for 10 s with impulses, and write an HTML report. Prints the report's path."
        ),
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--out", default="hapticrig-demo", metavar="DIR", help="output directory")
    p.add_argument(
        "--quick",
        action="store_true",
        help="Fig. 20 subset n = 2, f0 in {30, 100} Hz; 2 identification trials",
    )
    p.add_argument(
        "--identify-trials",
        type=int,
        default=4,
        metavar="N",
        help="identification trials (default 4; `hapticrig identify --trials` defaults to 10)",
    )
    p.add_argument("--margin", type=float, default=0.8, help="envelope margin (default 0.8)")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from ..demo import run_demo

    if args.identify_trials < 2:
        raise ValueError(
            f"--identify-trials must be >= 2 for a standard deviation, got {args.identify_trials}"
        )
    if not 0 < args.margin <= 1:
        raise ValueError(f"--margin must be in (0, 1], got {args.margin}; e.g. --margin 0.8")
    try:
        r = run_demo(
            args.out,
            quick=args.quick,
            identify_trials=args.identify_trials,
            progress=not args.quiet,
            margin=args.margin,
        )
    except KeyboardInterrupt:
        print(
            f"hapticrig demo: interrupted; force zeroed; partial results in "
            f"{args.out}/results.json, partial report in {args.out}/report/index.html",
            file=sys.stderr,
        )
        return 130
    print(
        f"identified model {r.model}; gains {r.gains}; results {r.results}; "
        f"Fig. 20 worst disagreement {100 * r.max_fig20_error:.2f} %; {r.wall_s:.1f} s",
        file=sys.stderr,
    )
    print(r.report)
    return 0
