"""``hapticrig identify``: excite a device, pick the structure, fit it, print Table IV, write
the model."""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

from ..experiments.trials import current_settings
from ..identify import identify, make_excitation_options, make_fit_options
from ..jsonsafe import dumps
from ..live import add_live_arguments, live_view

__all__ = ["register"]

EPILOG = """examples:
  hapticrig identify --trials 10 --objective both
  hapticrig identify --device "sim://phantom?delta=0.0015" --out calibration/coarse/model.json
  hapticrig identify --excitation prbs --duration 5 --trials 3 --json
  hapticrig identify --device "sim://phantom?mode_f_hz=80&mode_zeta=0.05&mode_mass_ratio=0.3"
  hapticrig identify --structure rigid --high-band-amplitude 0

Each trial is played by the real-time loop (lockstep on sim://, device clock
on hid:// and usb://) and logged to --log-dir/trial_NN.hrlog (default
identify-logs/ beside --out); the fit reads the records back from the logs.
The fit is a multiple-shooting output-error fit (Ceres) of
m x'' + b x' + c sgn(x') = F(t - td); the table gives the mean and standard
deviation over trials of each objective (the paper's Table IV). The model file
takes the means and the standard deviations over trials of --model-objective.

Structure: with --structure auto (default) the plant elements beyond the
rigid mass (amplifier lag, structural mode, stiction) are kept only when the
data supports them, judged on a held-out trial: trial 1 is fitted with each
candidate and scored on trial 2, and an element is added when the held-out
dBIC = N ln(RSS/RSS') - k ln N >= 10, the held-out residual sum of squares
falls by >= 10 % and its parameters are inside their ranges. The report says
which elements were kept and why, the band the excitation covered (a mode
above it cannot be seen) and flags residual-spectrum peaks the structure
leaves unexplained. Each trial adds a high-band chirp (--high-band, default
20 Hz .. 0.25/T, --high-band-amplitude 2 N) to the excitation so that a mode
up to 0.25/T (250 Hz at 1 kHz) shows in the data.
"""


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "identify",
        help="identify m, b, c of a device from excitation trials (Table IV)",
        description="Excite a device open loop through its interface, fit m, b and c "
        "to every trial with the l2 and/or l1 objective, print the mean and sigma over "
        "trials, and write the model file.",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--device", default="sim://phantom", help="device URI (default sim://phantom)")
    p.add_argument("--trials", type=int, default=10, help="number of trials (default 10)")
    p.add_argument("--objective", choices=("l2", "l1", "both"), default="both")
    p.add_argument("--duration", type=float, default=10.0, help="trial length [s] (default 10)")
    p.add_argument("--excitation", choices=("chirp", "multisine", "prbs"), default="chirp")
    p.add_argument("--amplitude", type=float, default=0.5, help="excitation amplitude [N]")
    p.add_argument(
        "--band", type=float, nargs=2, default=(2.0, 20.0), metavar=("F0", "F1"), help="band [Hz]"
    )
    p.add_argument("--rest", type=float, default=1.0, help="rest between trials [s]")
    p.add_argument("--position-range", type=float, default=0.1, help="allowed excursion [m]")
    p.add_argument("--max-force", type=float, default=0.0, help="force clip [N] (0: device)")
    p.add_argument(
        "--force-noise",
        type=float,
        default=0.0,
        help="unrecorded actuator noise 1 sigma [N] added to the written force (simulation)",
    )
    p.add_argument(
        "--breakaway-cycles",
        type=int,
        default=4,
        help="dwell-and-ramp cycles of 0.8 s appended to each trial so that stiction shows "
        "(0: none; default 4)",
    )
    p.add_argument(
        "--breakaway-peak",
        type=float,
        default=0.8,
        help="ceiling [N] of the breakaway ramps (default 0.8)",
    )
    p.add_argument("--seed", type=int, default=1, help="excitation / bootstrap seed")
    p.add_argument(
        "--high-band-amplitude",
        type=float,
        default=2.0,
        help="amplitude [N] of the high-band chirp added to each trial (0: none; default 2)",
    )
    p.add_argument(
        "--high-band",
        type=float,
        nargs=2,
        default=(20.0, 0.0),
        metavar=("F0", "F1"),
        help="high-band sweep [Hz] (F1 = 0: 0.25/T; default 20 0)",
    )
    g = p.add_argument_group("fit")
    g.add_argument("--segment-length", type=float, default=0.0, help="segment [s] (0: auto)")
    g.add_argument("--substeps", type=int, default=2, help="integration substeps per sample")
    g.add_argument("--epsilon", type=float, default=0.0, help="friction smoothing [m/s] (0: auto)")
    g.add_argument("--delay", type=float, default=0.0, help="known loop delay td [s]")
    g.add_argument("--estimate-delay", action="store_true", help="estimate td from the data")
    g.add_argument("--max-delay", type=float, default=0.01, help="largest td estimated [s]")
    g.add_argument("--bootstrap", type=int, default=0, help="segment-bootstrap refits per fit")
    g.add_argument(
        "--structure",
        default="auto",
        help='plant elements fitted: "auto" (selected on a held-out trial, default), "rigid", '
        'or amp_lag, mode, stiction joined by "+"',
    )
    p.add_argument("--out", type=Path, default=None, help="write the model file here")
    p.add_argument(
        "--log-dir",
        type=Path,
        default=None,
        help="directory of the real-time loop's logs (trial_NN.hrlog, rest_NN.hrlog); "
        "default: identify-logs beside --out, or a temporary directory removed at the end",
    )
    p.add_argument(
        "--clock",
        choices=("auto", "host", "device", "lockstep"),
        default="auto",
        help="loop clock (auto: lockstep on sim://, device clock on hid:// and usb://)",
    )
    p.add_argument(
        "--watchdog",
        type=float,
        default=0.1,
        help="stop a trial after this long without a fresh sample [s] (default 0.1)",
    )
    p.add_argument("--name", default=None, help="model name (default: the --out directory)")
    p.add_argument("--model-objective", choices=("l2", "l1"), default="l2")
    p.add_argument("--json", action="store_true", help="print JSON instead of the table")
    add_live_arguments(p)
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    if args.structure != "auto":
        make_fit_options("l2", structure=args.structure)  # ValueError: exit 2 before any trial
    eo = make_excitation_options(
        kind=args.excitation,
        duration_s=args.duration,
        trials=args.trials,
        amplitude_N=args.amplitude,
        band_Hz=tuple(args.band),
        rest_s=args.rest,
        force_noise_N=args.force_noise,
        position_range_m=args.position_range,
        max_force_N=args.max_force,
        seed=args.seed,
        clock=args.clock,
        watchdog_s=args.watchdog,
        high_band_amplitude_N=args.high_band_amplitude,
        high_band_Hz=tuple(args.high_band),
        breakaway_cycles=args.breakaway_cycles,
        breakaway_peak_N=args.breakaway_peak,
    )
    fit = {
        "segment_length": args.segment_length,
        "substeps": args.substeps,
        "epsilon": args.epsilon,
        "delay": args.delay,
        "estimate_delay": args.estimate_delay,
        "max_delay": args.max_delay,
        "bootstrap": args.bootstrap,
        "seed": args.seed,
    }
    log_dir = args.log_dir
    if log_dir is None and args.out is not None:
        log_dir = args.out.parent / "identify-logs"
    # The operator hooks of the trials (hapticrig.experiments.trial_settings), as validate's.
    hooks = current_settings()
    with tempfile.TemporaryDirectory(prefix="hapticrig-identify-") as tmp:
        try:
            with live_view(args, log_dir or tmp, directory=True) as logs:
                report = identify(
                    args.device,
                    objective=args.objective,
                    excitation_options=eo,
                    fit_options=fit,
                    log_dir=logs,
                    before_open=hooks.before_open,
                    after_configure=hooks.after_configure,
                    structure=args.structure,
                )
        except RuntimeError as e:  # the loop stopped the run (force zeroed) or a log failed
            print(f"hapticrig identify: {e}", file=sys.stderr)
            return 1
    model_objective = args.model_objective
    if model_objective not in report.results:
        model_objective = next(iter(report.results))
    if args.out is not None:
        name = args.name or args.out.parent.name or "device"
        model = report.model(model_objective, name=name)
        args.out.parent.mkdir(parents=True, exist_ok=True)
        model.save(str(args.out))
    if args.json:
        print(dumps(report.to_json(), indent=2))
    else:
        print(f"{report.device_info.get('name', args.device)} ({args.device})")
        print(
            f"{args.trials} trials of {args.duration:g} s {args.excitation}: "
            f"{report.excitation['summary']}"
        )
        print()
        print(report.structure_report())
        print()
        print(report.table())
        print()
        print(report.details())
        print(
            f"\nfit time {report.fit_seconds:.2f} s for {len(report.records)} trials "
            f"x {len(report.results)} objective(s)"
        )
        if args.out is not None:
            print(f"wrote {args.out} ({model_objective} model)")
        if log_dir is not None:
            print(f"logs: {len(report.log_paths)} trial logs in {log_dir}")
        else:
            print("logs: not kept (give --log-dir or --out)")
    return 0
