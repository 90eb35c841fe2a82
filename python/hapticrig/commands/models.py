"""``hapticrig models``: list or show the shipped device models."""

from __future__ import annotations

import argparse

from ..jsonsafe import dumps
from ..model import calibration_dir, load_model, model_names

__all__ = ["register"]


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "models",
        help="list the shipped device models, or show one",
        description="List the shipped device models (calibration/NAME/model.json), or show one.",
        epilog="examples:\n  hapticrig models\n  hapticrig models phantom --json",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("name", nargs="?", help="model name or file to show")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    if args.name is None:
        names = model_names()
        if args.json:
            print(dumps({"calibration_dir": str(calibration_dir()), "models": names}))
        else:
            for name in names:
                print(f"{name:10s} {load_model(name).description}")
        return 0
    model = load_model(args.name)
    if args.json:
        print(dumps(model.to_dict(), indent=2))
    else:
        d = model
        print(f"{d.name}: {d.description}")
        print(f"  m = {d.m} kg, b = {d.b} Ns/m, c = {d.c} N")
        print(f"  delta = {d.delta} m, T = {d.T} s, td = {d.td} s")
    return 0
