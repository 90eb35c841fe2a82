"""The ``hapticrig`` command.

Sub-commands live in :mod:`hapticrig.commands`: each module there defines
``register(subparsers)``, which adds one or more sub-commands whose parsers
set ``func``. ``func(args)`` returns the process exit code.
"""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys
from collections.abc import Sequence

from . import commands
from .version import __version__

__all__ = ["build_parser", "main"]

EPILOG = """examples:
  hapticrig demo                # identify, predict, validate, export, report (simulated Phantom)
  hapticrig limits --device phantom
  hapticrig classify --device example --K 500 --B 2 --f0 50 --n 2 --json
  hapticrig COMMAND --help      (each command lists its own examples)
"""


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="hapticrig",
        description="Identify a haptic device, predict its safe stiffness and damping, "
        "and validate the prediction on the device (simulated by default).",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--version", action="version", version=f"hapticrig {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for info in sorted(pkgutil.iter_modules(commands.__path__), key=lambda i: i.name):
        if info.name.startswith("_"):
            continue
        module = importlib.import_module(f"{commands.__name__}.{info.name}")
        module.register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except (ValueError, FileNotFoundError) as exc:
        print(f"hapticrig {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"hapticrig {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
