"""``hapticrig log info|export``: inspect and convert loop log files."""

from __future__ import annotations

import argparse

from ..jsonsafe import dumps
from ..logfile import export_csv, export_mcap, info, load

__all__ = ["register"]

EPILOG = """examples:
  hapticrig log info run.hrlog
  hapticrig log info run.hrlog --json
  hapticrig log export run.hrlog --format csv            (writes run.csv)
  hapticrig log export run.hrlog --format mcap -o run.mcap   (open in Foxglove)
"""


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "log",
        help="inspect or export a loop log file",
        description="Inspect or export a hapticrig loop log (schema hapticrig.log/1).",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    lsub = p.add_subparsers(dest="log_command", metavar="ACTION", required=True)
    i = lsub.add_parser("info", help="records, time span, overruns, drops, stop reason")
    i.add_argument("file", help="log file")
    i.add_argument("--json", action="store_true", help="print JSON")
    i.set_defaults(func=_info)
    e = lsub.add_parser(
        "export",
        help="write the records as CSV or MCAP",
        description="CSV: one row per tick, a header row of field names (units in the "
        "names). MCAP: one JSON message per tick on /hapticrig/tick with a JSON schema, "
        "the log header as metadata; Foxglove plots it directly.",
    )
    e.add_argument("file", help="log file")
    e.add_argument("--format", choices=("csv", "mcap"), required=True)
    e.add_argument(
        "-o", "--output", default=None, help="output file (default: FILE with the format's suffix)"
    )
    e.set_defaults(func=_export)


def _info(args: argparse.Namespace) -> int:
    li = info(args.file)
    if args.json:
        print(dumps(li.to_dict(), indent=2))
        return 0
    log = load(args.file, check=False)
    h = log.header
    law = h.get("law") or {}
    dev = h.get("device") or {}
    loop = h.get("loop") or {}
    print(
        f"{args.file}: {li.records} records, "
        + (f"{li.first_time_s:.6f} s .. {li.last_time_s:.6f} s" if li.records else "empty")
    )
    print(
        f"  device {dev.get('uri', '?')} ({dev.get('name', '?')}), "
        f"clock {loop.get('clock', '?')} at {loop.get('rate_hz', '?')} Hz"
    )
    if law:
        print(
            f"  law K = {law.get('K_N_per_m')} N/m, B = {law.get('B_Ns_per_m')} Ns/m, "
            f"f0 = {law.get('f0_Hz')} Hz, n = {law.get('n')}"
        )
    print(
        f"  overruns {li.overruns}, dropped "
        f"{'unknown' if li.dropped is None else li.dropped}, corrupt {li.corrupt}, "
        f"torn tail {li.torn_bytes} bytes"
    )
    if li.clean:
        print(f"  ended: {li.reason}: {h['summary'].get('message', '')}")
    else:
        print("  ended without a summary (the run was killed); records up to the crash")
    return 0


def _export(args: argparse.Namespace) -> int:
    if args.format == "csv":
        out = export_csv(args.file, args.output)
    else:
        out = export_mcap(args.file, args.output)
    print(f"wrote {out}")
    return 0
