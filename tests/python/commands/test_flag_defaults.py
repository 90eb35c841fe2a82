"""The same flag has the same default in every command of the demo/report/device group
(demo, report, export-gains, identify, simulate, log, models, devices), and the run
command's law flags agree with simulate's."""

from __future__ import annotations

import argparse
from collections import defaultdict

from hapticrig.cli import build_parser

COMMANDS = ("demo", "report", "export-gains", "identify", "simulate", "log", "models", "devices")
# --out names a directory (demo, report) or a file (export-gains, identify, simulate):
# demo writes into ./hapticrig-demo by default, the others need to be told
DIFFERENT_MEANING = {"--out"}


def _subparsers(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    out: dict[str, argparse.ArgumentParser] = {}
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                out[name] = sub
                out.update({f"{name} {k}": v for k, v in _subparsers(sub).items()})
    return out


def _defaults(sub: argparse.ArgumentParser) -> dict[str, object]:
    return {
        opt: action.default
        for action in sub._actions
        if action.option_strings and action.dest != "help"
        for opt in action.option_strings
        if opt.startswith("--")
    }


def test_a_flag_shared_by_commands_has_one_default() -> None:
    subs = _subparsers(build_parser())
    seen: dict[str, dict[object, list[str]]] = defaultdict(lambda: defaultdict(list))
    for name, sub in subs.items():
        if name.split()[0] not in COMMANDS:
            continue
        for opt, default in _defaults(sub).items():
            seen[opt][repr(default)].append(name)
    differing = {
        opt: dict(by_default)
        for opt, by_default in seen.items()
        if len(by_default) > 1 and opt not in DIFFERENT_MEANING
    }
    assert not differing, differing


def test_simulate_renders_the_law_run_renders_by_default() -> None:
    # the same spring-damper flags default alike in `simulate` and `run`
    subs = _subparsers(build_parser())
    sim, run = _defaults(subs["simulate"]), _defaults(subs["run"])
    for opt in ("--B", "--f0", "--n", "--duration", "--device"):
        assert sim[opt] == run[opt], (opt, sim[opt], run[opt])
