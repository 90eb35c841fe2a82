"""``hapticrig report``: the HTML page with PNG plots, from a model, gains and/or results."""

from __future__ import annotations

import argparse

__all__ = ["register"]

EPILOG = """examples:
  # regenerate the demo's report from its saved results
  hapticrig report --out hapticrig-demo/report --results hapticrig-demo/results.json
  # a model and an exported envelope only (K-B regions with the gains marked)
  hapticrig report --out report --model calibration/phantom/model.json --gains gains.json
  # a design sweep's atlas (alone or beside the rest)
  hapticrig report --out report --sweep atlas-run
"""


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "report",
        help="write the HTML report (identified model, regions, predicted vs measured)",
        description=(
            "Write DIR/index.html with PNG figures: the identified model with its "
            "uncertainties, the K-B regions with the exported gains marked, predicted "
            "against measured boundaries (Figs. 20 and 21) and limit-cycle time histories. "
            "--results is the results.json `hapticrig demo` keeps in its output directory."
        ),
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--out", required=True, metavar="DIR", help="directory of the page")
    p.add_argument("--model", default=None, metavar="FILE", help="model file or shipped name")
    p.add_argument("--gains", default=None, metavar="FILE", help="envelope file (gains.json)")
    p.add_argument("--results", default=None, metavar="FILE", help="demo results.json")
    p.add_argument(
        "--sweep", default=None, metavar="DIR", help="a `hapticrig sweep --out` directory (atlas)"
    )
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    from ..envelope import load_envelope
    from ..model import load_model
    from ..report import load_results, write_report

    if args.model is None and args.gains is None and args.results is None and not args.sweep:
        raise ValueError(
            "nothing to report: give --results FILE (e.g. hapticrig-demo/results.json), "
            "--model FILE, --gains FILE or --sweep DIR"
        )
    extra = []
    if args.sweep is not None:
        from ..sweep import report_section

        extra.append(report_section(args.sweep))
    results = load_results(args.results) if args.results is not None else None
    model = load_model(args.model) if args.model is not None else None
    gains = load_envelope(args.gains) if args.gains is not None else None
    index = write_report(args.out, results=results, model=model, gains=gains, extra_sections=extra)
    print(index)
    return 0
