"""``hapticrig validate``: run a registered experiment, measured beside predicted.

Everything about an experiment (options, run, prediction, table row and
columns, figure) comes from its registry entry
(:data:`hapticrig.experiments.EXPERIMENTS`); this command only reads the
flags into a :class:`~hapticrig.device.DeviceSpec`, the experiment's options
and the law settings, and prints the rows.
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
from typing import Any

from ..device import DeviceSpec
from ..experiments import (
    EXCITATIONS,
    EXPERIMENTS,
    LawSpec,
    Setting,
    current_settings,
    experiment,
    trial_settings,
)
from ..jsonsafe import json_safe
from ..live import add_live_arguments, with_live_view

__all__ = ["register"]

EPILOG = """examples:
  # Fig. 20 point: uncoupled K_max of the Phantom with td = 5 ms
  hapticrig validate --experiment stability --B 0.5 --f0 30 --n 2 --td 0.005
  # the whole Fig. 20 grid, as JSON, with the figure
  hapticrig validate --experiment stability --B 0 0.5 1 --f0 20 30 50 100 --n 1 2 3 \\
      --td 0.005 --json --plot fig20.png
  # friction off: measured against the exact boundary (21)
  hapticrig validate --device "sim://phantom?c=0" --experiment stability --B 1 --f0 50 --n 1 \\
      --td 0.005
  # Fig. 21: primed malicious user's onset against (52), Delta = 1.5 mm
  hapticrig validate --experiment malicious-touch --delta 1.5e-3 --B 0 0.1 0.2 0.4 --f0 30 --n 1
  # malicious touch at the paper's anchors K = 30 and 150 N/m (B = 0.2), human-like presses
  hapticrig validate --experiment malicious-touch --delta 1.5e-3 --B 0.2 --f0 30 --n 1 \\
      --K 30 150 --user human --json
  # uncoupled limit cycles at K = 150 and 350 N/m with force histories (Fig. 21(c))
  hapticrig validate --experiment uncoupled-limit-cycle --delta 1.5e-3 --B 0.2 --f0 30 --n 1 \\
      --K 150 350 --plot fig21c.png
  # a scene's experiments (its [[experiment]] tables), on its device or another one
  hapticrig validate --scene calibration/phantom/fig20.toml
  hapticrig validate --scene calibration/phantom/fig21.toml --device "sim://phantom?delta=0.002"
  # the unilateral wall instead of the spring-damper, and the simulator's initial-velocity impulse
  hapticrig validate --experiment stability --law wall --B 0.5 --f0 30 --n 2 --td 0.005 \
      --excitation initial-velocity
  # a general LTI law (num/den in powers of 1/z, JSON or TOML) for 5 s on the loop
  hapticrig validate --experiment run --law lti:law.json --duration 5
"""


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "validate",
        help="run a validation experiment (Section VI) and compare with the prediction",
        description=(
            "Run a registered experiment on a device and print what was measured beside "
            "what the analysis predicts, with their ratio. "
            + " ".join(f"{e.name}: {e.description}." for e in EXPERIMENTS.values())
            + " Without --K the limit-cycle experiments search for the onset K."
        ),
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "--device",
        default=None,
        help="device URI or model file/name (default sim://phantom, or the scene's device)",
    )
    p.add_argument(
        "--scene",
        default=None,
        metavar="FILE",
        help="run a scene file's experiments (--device overrides its device)",
    )
    p.add_argument("--experiment", default=None, choices=tuple(EXPERIMENTS))
    p.add_argument(
        "--law",
        default="spring-damper",
        metavar="LAW",
        help="law rendered: spring-damper (default), wall, wall:POSITION_M or lti:FILE "
        "(JSON/TOML with num, den in powers of 1/z; for run and impulse-run)",
    )
    p.add_argument("--B", type=float, nargs="+", default=None, help="virtual damping [Ns/m]")
    p.add_argument("--f0", type=float, nargs="+", default=None, help="filter cut-off [Hz]")
    p.add_argument("--n", type=int, nargs="+", default=None, help="filter order")
    p.add_argument(
        "--K",
        type=float,
        nargs="+",
        default=None,
        help="stiffness [N/m] for fixed-K trials (default: search the boundary or onset)",
    )
    group = p.add_argument_group("device overrides (appended to a sim:// URI's query)")
    group.add_argument("--td", type=float, default=None, help="delay [s]")
    group.add_argument("--c", type=float, default=None, help="Coulomb friction [N]")
    group.add_argument("--delta", type=float, default=None, help="quantization interval [m]")
    group.add_argument("--kappa", type=float, default=None, help="encoder initialization κ")
    p.add_argument(
        "--v0",
        type=float,
        default=None,
        help="impulse's velocity [m/s] (the experiment's default: 1.0 for stability, 0.3 "
        "for uncoupled-limit-cycle and impulse-run)",
    )
    p.add_argument(
        "--excitation",
        choices=EXCITATIONS,
        default=None,
        help="how the impulse is given: force-pulse (default, every device) or "
        "initial-velocity (the simulated device starts at v0; sim only)",
    )
    p.add_argument(
        "--rel-tol",
        type=float,
        default=None,
        help="bisection tolerance, relative (the experiment's default: 1e-3)",
    )
    p.add_argument(
        "--user",
        choices=("primed", "human"),
        default=None,
        help="malicious-touch user: primed worst case (default) or a sweep of human-like presses",
    )
    hw = p.add_argument_group("real devices (hid://, usb://): the same loop, paced, with safety")
    hw.add_argument(
        "--model",
        default=None,
        metavar="FILE|NAME",
        help="the device's model for the predictions (or put #model=FILE in the URI)",
    )
    hw.add_argument(
        "--clock",
        choices=("device", "host"),
        default=None,
        help="pace a rig on its reports or on host deadlines (default: the device's "
        "natural clock, lockstep on sim://)",
    )
    hw.add_argument(
        "--duration",
        type=float,
        default=None,
        metavar="S",
        help="run length [s] of run and impulse-run; malicious-touch on a real device: "
        "record a person's touch for S seconds (the scripted users are simulated only)",
    )
    p.add_argument("--json", action="store_true", help="print JSON")
    p.add_argument("--plot", default=None, metavar="PNG", help="save a figure like Fig. 20/21")
    add_live_arguments(p)
    p.set_defaults(func=with_live_view(_run))


def _device(args: argparse.Namespace) -> DeviceSpec:
    keys = {
        name: getattr(args, name)
        for name in ("td", "c", "delta", "kappa")
        if getattr(args, name) is not None
    }
    spec = DeviceSpec.parse(args.device, model=args.model)
    if keys and not spec.simulated:
        raise ValueError(
            f"--td/--c/--delta/--kappa override a simulated device; {args.device!r} is not one"
        )
    return spec.with_keys(keys)


def _options(args: argparse.Namespace, name: str) -> Any:
    exp = experiment(name)
    flags = {
        "impulse_velocity_m_s": ("--v0", args.v0),
        "excitation": ("--excitation", args.excitation),
        "rel_tol": ("--rel-tol", args.rel_tol),
        "user": ("--user", args.user),
    }
    if name == "malicious-touch":
        flags["recording_s"] = ("--duration", args.duration)
    else:
        flags["duration_s"] = ("--duration", args.duration)
    given = {field: value for field, (_, value) in flags.items() if value is not None}
    wrong = [flags[f][0] for f in given if f not in exp.option_names]
    if wrong:
        raise ValueError(f"{', '.join(wrong)} does not apply to the {name} experiment; drop it")
    return exp.options(**given)


def _settings_for(args: argparse.Namespace) -> Any:
    """The trial settings in force, with ``--clock`` if given (else the device's natural one)."""
    s = current_settings()
    return s if args.clock is None else s._replace(clock=args.clock)


def _emit(args: argparse.Namespace, rows: list[dict[str, Any]], device: str) -> None:
    if len(rows) == 1:
        payload: dict[str, Any] = {"experiment": args.experiment, "device": device, **rows[0]}
    else:
        payload = {"experiment": args.experiment, "device": device, "results": rows}
    print(json.dumps(json_safe(payload), indent=2))


def _run_scene(args: argparse.Namespace) -> int:
    from ..scene import load_scene
    from ..scene_run import run_scene

    for flag in ("experiment", "B", "f0", "n", "K"):
        if getattr(args, flag) is not None:
            raise ValueError(
                f"--scene takes its experiments from the file; drop --{flag} "
                "(or drop --scene to give the experiment on the command line)"
            )
    scene = load_scene(args.scene)
    if args.device is None:
        args.device = scene.device
    device = _device(args)
    with trial_settings(_settings_for(args)):
        result = run_scene(
            scene,
            device,
            rel_tol=args.rel_tol if args.rel_tol is not None else 1e-3,
            stream=sys.stderr if args.json else sys.stdout,
        )
    if args.json:
        print(json.dumps(json_safe(result.to_dict()), indent=2))
    return 0


def _settings(args: argparse.Namespace, law: LawSpec, needs_gains: bool) -> list[Setting]:
    if not law.has_gains:
        for flag in ("B", "f0", "n", "K"):
            if getattr(args, flag) is not None:
                raise ValueError(
                    f"--law {args.law} is a fixed LTI law: drop --{flag} (its Q(z) is num/den)"
                )
        return [Setting(0.0, None, 0, None, law)]
    need = ("B", "f0", "n") + (("K",) if not needs_gains else ())
    missing = [f"--{f}" for f in need if getattr(args, f) is None]
    if missing:
        raise ValueError(
            f"validate --experiment {args.experiment} needs {', '.join(missing)}; e.g. "
            "hapticrig validate --experiment stability --B 0.5 --f0 30 --n 2 --td 0.005"
        )
    Ks = args.K if args.K is not None else [None]
    return [
        Setting(B, f0, n, K, law)
        for (B, f0, n), K in itertools.product(itertools.product(args.B, args.f0, args.n), Ks)
    ]


def _run(args: argparse.Namespace) -> int:
    if args.scene is not None:
        return _run_scene(args)
    missing = [f"--{f}" for f in ("experiment", "B", "f0", "n") if getattr(args, f) is None]
    if args.experiment is None or (missing and LawSpec.parse(args.law).has_gains):
        raise ValueError(
            f"validate needs {', '.join(missing) or '--experiment'} (or --scene FILE); e.g. "
            "hapticrig validate --experiment stability --B 0.5 --f0 30 --n 2 --td 0.005"
        )
    exp = experiment(args.experiment)
    law = LawSpec.parse(args.law)
    if exp.needs_gains and not law.has_gains:
        raise ValueError(
            f"the {exp.name} experiment varies K, B, f0, n; --law {args.law} is a fixed LTI "
            "law: use it with --experiment run or impulse-run"
        )
    if args.device is None:
        args.device = "sim://phantom"
    spec = _device(args)
    model = spec.model()
    options = _options(args, exp.name)
    settings = _settings(args, law, exp.needs_gains)
    keep = bool(args.plot)
    with trial_settings(_settings_for(args)):
        results = [exp.run(spec, s, options, None, keep) for s in settings]
    rows = [exp.row(r) for r in results]
    if args.json:
        _emit(args, rows, spec.text)
    else:
        print(f"{exp.name} on {spec.text} ({law.kind}): measured beside {exp.prediction}")
        print(exp.table(rows))
    if args.plot:
        if exp.plot is None:
            raise ValueError(f"the {exp.name} experiment has no figure; drop --plot")
        exp.plot(model, results, args.plot, f"{exp.name}, {spec.text}")
        print(f"figure written to {args.plot}", file=sys.stderr)
    return 0
