"""``hapticrig run``: render a control law on a device with the real-time loop."""

from __future__ import annotations

import argparse
import json
import sys
import tomllib
from pathlib import Path
from typing import Any

from ..device import DeviceSpec
from ..envelope import (
    EnvelopeError,
    GainsOutsideEnvelope,
    check_device,
    check_gains,
    load_envelope,
)
from ..experiments.laws import LawSpec
from ..live import add_live_arguments, live_view
from ..loop import (
    ForcePulse,
    GainsEnvelopeError,
    GainsRefused,
    LoopOptions,
    RealtimeOptions,
    run_law,
)

__all__ = ["register"]

EPILOG = """examples:
  hapticrig run --K 500 --B 0.5 --f0 100 --n 2 --duration 10 --log run.hrlog
  hapticrig run --law wall --K 800 --B 0.5 --f0 100 --n 2 --wall-position 0.001 \\
      --device 'sim://phantom?F_ext=0.5' --duration 2 --log wall.hrlog
  hapticrig run --law lti:law.json --device hid://1209:4852 --duration 5 --log lti.hrlog
  hapticrig run --device 'sim://phantom?x0=0.002' --K 800 --B 0.5 --f0 100 --n 2 \\
      --duration 5 --log run.hrlog --gains gains.json
  hapticrig run --device 'hid://1209:4852/SN1#model=calibration/rig/model.json' \\
      --K 300 --B 0.2 --f0 50 --n 1 --gains gains.json
  hapticrig run --K 200 --B 0.5 --f0 100 --n 2 --gains gains.json \\
      --gain-schedule steps.json --duration 5 --log steps.hrlog
  # steps.json: [{"t_s": 1.0, "K_N_per_m": 400}, {"t_s": 2.0, "K_N_per_m": 800, "ramp_s": 1.0}]
  hapticrig run --device hid://1209:4852 --clock device --K 300 --B 0.2 --f0 50 --n 1 \\
      --duration 30 --log rig.hrlog --fifo 80 --mlock --cpu 1
  # watch it in Foxglove (ws://localhost:8765, layout rig/foxglove/hapticrig-live.json)
  hapticrig run --K 500 --B 0.5 --f0 100 --n 2 --duration 60 --clock host --live --live-wait 30

laws (--law): spring-damper F = -[K + B H(z)^n D(z)] x_hat (paper Eq. 15);
wall: the same on penetration past --wall-position only, never pulling;
lti:FILE: F = -Q(z) x_hat with Q = num/den in powers of z^-1 from a JSON or
TOML file holding num = [...] and den = [...] (no K, B, f0, n).

gains envelope (--gains): the C++ loop reads and enforces it. It refuses to
start, before any force, when the gains are outside it, the device's serial or
the model named with #model= differs, or the file is malformed; --unsafe runs
anyway and the log header records it ("gains": {"unsafe": true, ...}). Each
change of a --gain-schedule (a JSON list, or TOML [[steps]], of t_s [s] and any
of K_N_per_m, B_Ns_per_m, f0_Hz, n, ramp_s [s]) is checked by the loop before it
takes effect; a refused change keeps the last allowed gains and is logged
(record flag gain_refused, an event in the summary).

exit status: 0 completed, 1 stopped by a safety interlock, the device or the
watchdog, 2 bad arguments or gains refused by the envelope, 130 interrupted.
"""


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "run",
        help="render a control law on a device with the real-time loop and log every tick",
        description="Render a control law (spring-damper, wall or LTI) on a device with the "
        "real-time loop and its safety monitor, log every tick, print loop statistics.",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "--device",
        default="sim://phantom",
        help="device URI, optionally with #model=FILE (the model the gains were exported "
        "for), or a model file or shipped name simulated (default sim://phantom)",
    )
    p.add_argument(
        "--law",
        default="spring-damper",
        help="spring-damper, wall, wall:POSITION_M or lti:FILE (default spring-damper)",
    )
    g = p.add_argument_group("spring-damper and wall parameters")
    g.add_argument("--K", type=float, default=None, help="virtual stiffness [N/m] (required)")
    g.add_argument("--B", type=float, default=0.0, help="virtual damping [Ns/m] (default 0)")
    g.add_argument("--f0", type=float, default=100.0, help="low-pass cut-off [Hz] (default 100)")
    g.add_argument("--n", type=int, default=1, help="number of low-pass filters (default 1)")
    g.add_argument(
        "--wall-position",
        type=float,
        default=None,
        help="wall position [m] (wall only; default 0, or the POSITION_M of wall:POSITION_M)",
    )
    p.add_argument("--duration", type=float, default=10.0, help="run length [s] (default 10)")
    p.add_argument("--log", default=None, help="log file to write (every tick)")
    p.add_argument(
        "--rate",
        type=float,
        default=None,
        help="loop rate [Hz], 250..10000 (default: the device's report rate)",
    )
    p.add_argument(
        "--clock",
        choices=("host", "device", "lockstep"),
        default=None,
        help="pacing: host deadlines, device reports, or unpaced (default: the device's own, "
        "lockstep on sim://, host on a rig)",
    )
    e = p.add_argument_group("excitation")
    e.add_argument(
        "--impulse",
        type=float,
        default=0.0,
        help="force impulse at the start [N s], an open-loop pulse within the force limit "
        "(default 0: none)",
    )
    p.add_argument(
        "--gains", default=None, help="safe-gains envelope file (gains.json) the loop enforces"
    )
    p.add_argument(
        "--unsafe",
        action="store_true",
        help="run even outside the envelope (recorded in the log header)",
    )
    p.add_argument(
        "--gain-schedule",
        default=None,
        metavar="FILE",
        help="gain changes during the run (JSON list or TOML [[steps]] of t_s and any of "
        "K_N_per_m, B_Ns_per_m, f0_Hz, n, ramp_s), each checked against --gains",
    )
    s = p.add_argument_group("safety")
    s.add_argument(
        "--max-force",
        type=float,
        default=0.0,
        help="force saturation [N] (default 0: the device's limit)",
    )
    s.add_argument(
        "--velocity-limit",
        type=float,
        default=1.0,
        help="brake above this speed [m/s] (default 1; 0 disables)",
    )
    s.add_argument(
        "--no-instability-detector",
        action="store_true",
        help="do not stop on a growing oscillation",
    )
    s.add_argument(
        "--watchdog",
        type=float,
        default=0.1,
        help="stop if no fresh sample for this long [s] (default 0.1)",
    )
    r = p.add_argument_group("real time")
    r.add_argument("--fifo", type=int, default=0, help="SCHED_FIFO priority 1..99 (default off)")
    r.add_argument("--mlock", action="store_true", help="lock memory (mlockall)")
    r.add_argument("--cpu", type=int, default=-1, help="pin the loop to this CPU")
    add_live_arguments(p)
    p.add_argument("--json", action="store_true", help="print the run summary as JSON")
    p.set_defaults(func=_run)


def law_from_args(args: argparse.Namespace) -> LawSpec:
    """The law named by ``--law`` with the gain flags applied.

    Raises
    ------
    ValueError
        An unknown law, gains given to an LTI law, or no ``--K`` for a
        spring-damper or wall (the message names the flag).
    """
    spec = LawSpec.parse(args.law)
    if not spec.has_gains:
        if args.K is not None or args.B != 0.0 or args.wall_position is not None:
            raise ValueError(
                f"--law {args.law}: an LTI law takes its Q(z) from the file (num, den); "
                "drop --K/--B/--wall-position"
            )
        return spec
    if args.K is None:
        raise ValueError(f"--law {spec.kind} needs --K (virtual stiffness [N/m])")
    if args.wall_position is not None and spec.kind != "wall":
        raise ValueError("--wall-position is a wall's parameter; add --law wall")
    spec = spec.with_gains(K=args.K, B=args.B, f0=args.f0, n=args.n)
    if spec.kind == "wall" and args.wall_position is not None:
        spec = LawSpec(
            "wall", spec.K, spec.B, spec.f0, spec.n, wall_position=float(args.wall_position)
        )
    return spec


def load_gain_schedule(path: str | Path) -> list[dict[str, Any]]:
    """The steps of a gain-schedule file: a JSON list (or ``{"steps": [...]}``) or a
    TOML file of ``[[steps]]`` tables; the loop validates each step's fields.

    Raises
    ------
    ValueError
        The file is not JSON/TOML or holds no list of steps (the message names it).
    FileNotFoundError
        ``path`` does not exist.
    """
    path = Path(path)
    text = path.read_text()
    try:
        data: Any = tomllib.loads(text) if path.suffix == ".toml" else json.loads(text)
    except (json.JSONDecodeError, tomllib.TOMLDecodeError) as exc:
        raise ValueError(f"--gain-schedule {path}: not valid JSON or TOML: {exc}") from exc
    steps = data.get("steps") if isinstance(data, dict) else data
    if not isinstance(steps, list):
        raise ValueError(
            f"--gain-schedule {path}: expected a list of steps (or 'steps' = [...]), "
            f'e.g. [{{"t_s": 1.0, "K_N_per_m": 300}}]'
        )
    return steps


def options_from_args(args: argparse.Namespace) -> LoopOptions:
    """The loop options of the command line."""
    opts = LoopOptions(
        rate_hz=args.rate,
        duration_s=args.duration,
        clock=args.clock,
        watchdog_s=args.watchdog,
        realtime=RealtimeOptions(fifo_priority=args.fifo, lock_memory=args.mlock, cpu=args.cpu),
    )
    opts.safety.max_force_N = args.max_force
    opts.safety.velocity_limit_m_s = args.velocity_limit
    opts.safety.instability.enabled = not args.no_instability_detector
    opts.gains = getattr(args, "gains", None)
    opts.unsafe = bool(getattr(args, "unsafe", False))
    schedule = getattr(args, "gain_schedule", None)
    if schedule is not None:
        opts.gain_schedule = load_gain_schedule(schedule)
    return opts


def _named_model(device: DeviceSpec) -> Any:
    """The model the user named with ``#model=``: its file (hashed as it is), or the
    shipped model of that name; None when none was named."""
    ref = device.model_ref
    if ref is None:
        return None
    return ref if Path(ref).is_file() else device.model()


def envelope_guard(
    gains: str | None, spec: LawSpec, *, unsafe: bool, device: DeviceSpec | None = None
) -> Any:
    """The ``before_run`` record of ``--gains``: the Python reader's view of the run.

    The C++ loop reads and enforces the envelope itself (``LoopOptions.gains``):
    it refuses the run, before any force, with ``GainsRefused``. This reads the
    file first with :func:`~hapticrig.envelope.load_envelope` (a malformed file is
    refused here, before the device is opened, with the Python reader's message)
    and writes its check into the log header as ``"envelope"`` (the serial, the
    model file named with ``#model=``, the gains); the loop's own check is the
    header's ``"gains"``.
    """
    envelope = None if gains is None else load_envelope(gains)
    model = None if device is None else _named_model(device)

    def before_run(description: dict[str, Any]) -> dict[str, Any]:
        header: dict[str, Any] = {"envelope": None}
        if envelope is None:
            return header
        binding = check_device(envelope, description, model=model)
        if not spec.has_gains:
            violations = [
                "the envelope bounds spring-damper gains (K, B, f0, n); an LTI law has none, "
                "so it cannot be checked"
            ]
            check: dict[str, Any] = {"inside": False, "violations": violations}
        else:
            # The binding (serial, model) is check_device's; here only the gains.
            gains_check = check_gains(
                envelope,
                spec.K,
                spec.B,
                float(spec.f0 or 0.0),
                spec.n,
                device_serial=envelope.get("device_serial"),
            )
            check = gains_check.to_dict()
        if binding:
            check["violations"] = [*binding, *check["violations"]]
            check["inside"] = False
        header["envelope"] = {
            "file": envelope["_path"],
            "model_hash": envelope["model_hash"],
            "unsafe": unsafe,
            **check,
        }
        if not check["inside"] and unsafe:  # (without --unsafe the loop refuses the run)
            text = "; ".join(check["violations"])
            print(
                f"hapticrig: warning: --unsafe: running outside the envelope: {text}",
                file=sys.stderr,
            )
        return header

    return before_run


def _run(args: argparse.Namespace) -> int:
    device = DeviceSpec.parse(args.device)
    spec = law_from_args(args)
    opts = options_from_args(args)
    excitation = ForcePulse.from_impulse(args.impulse) if args.impulse != 0.0 else None
    if args.gains is not None:
        opts.model = _named_model(device)  # the loop checks its hash (and a file's bytes)
    before_run = envelope_guard(args.gains, spec, unsafe=args.unsafe, device=device)
    with live_view(args, args.log) as log_path:  # --live: a log is kept for the stream
        try:
            run = run_law(
                device,
                spec.build,
                opts,
                excitation=excitation,
                log_path=log_path,
                log_header={"command": "hapticrig run", "law_spec": spec.describe()},
                before_run=before_run,
                keep_records=False,
            )
        except GainsRefused as exc:  # the loop's refusal, before any force
            raise GainsOutsideEnvelope(str(exc)) from exc
        except GainsEnvelopeError as exc:
            raise EnvelopeError(str(exc)) from exc
    summary = run.summary
    if args.json:
        out = summary.to_dict()
        out.update(device=run.device, law=run.header["law"], log=run.log)
        out["log_path"] = None if args.log is None else str(run.log_path)
        print(json.dumps(out, indent=2))
    else:
        print(f"law: {spec.describe()} on {run.device['uri']} ({run.device['name']})")
        print(summary.report(), end="")
        if args.log is not None and run.log is not None:
            w = run.log
            print(
                f"log: {run.log_path}: {w['records_written']} records, ring dropped "
                f"{w['ring_dropped']}, lost to disk errors {w['disk_lost_records']}"
                + (f" ({w['last_disk_error']})" if w["last_disk_error"] else "")
            )
    if summary.reason == "interrupted":
        print("hapticrig run: interrupted; force zeroed, log closed", file=sys.stderr)
        return 130
    if summary.reason not in ("completed", "stop requested"):
        print(f"hapticrig run: stopped: {summary.message}", file=sys.stderr)
        return 1
    return 0
