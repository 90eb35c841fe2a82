"""``hapticrig run``: render the spring-damper on a device with the real-time loop."""

from __future__ import annotations

import argparse
import json
import sys

from ..live import add_live_arguments, live_view
from ..runner import LoopSettings, run_spring_damper

__all__ = ["register"]

EPILOG = """examples:
  hapticrig run --K 500 --B 0.5 --f0 100 --n 2 --duration 10 --log run.hrlog
  hapticrig run --device 'sim://phantom?x0=0.002' --K 800 --B 0.5 --f0 100 --n 2 \\
      --duration 5 --log run.hrlog --gains gains.json
  hapticrig run --device hid://1209:4852 --clock device --K 300 --B 0.2 --f0 50 --n 1 \\
      --duration 30 --log rig.hrlog --fifo 80 --mlock --cpu 1
  # watch it in Foxglove (ws://localhost:8765, layout rig/foxglove/hapticrig-live.json)
  hapticrig run --K 500 --B 0.5 --f0 100 --n 2 --duration 60 --live --live-wait 30

exit status: 0 completed, 1 stopped by a safety interlock, the device or the
watchdog, 2 bad arguments or gains refused by the envelope, 130 interrupted.
"""


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "run",
        help="render a spring-damper on a device with the real-time loop and log every tick",
        description="Render F = -[K + B H(z)^n D(z)] x_hat (paper Eq. 15) on a device "
        "with the paced real-time loop, log every tick, print loop statistics.",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--device", default="sim://phantom", help="device URI (default sim://phantom)")
    p.add_argument("--K", type=float, required=True, help="virtual stiffness [N/m]")
    p.add_argument("--B", type=float, default=0.0, help="virtual damping [Ns/m] (default 0)")
    p.add_argument("--f0", type=float, default=100.0, help="low-pass cut-off [Hz] (default 100)")
    p.add_argument("--n", type=int, default=1, help="number of low-pass filters (default 1)")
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
        default="host",
        help="pacing: host deadlines, device reports, or unpaced (default host); a sim:// "
        "device makes its reports as fast as they are read, so 'device' runs it unpaced",
    )
    p.add_argument("--gains", default=None, help="safe-gains envelope file (gains.json)")
    p.add_argument("--unsafe", action="store_true", help="run even outside the envelope")
    g = p.add_argument_group("safety")
    g.add_argument(
        "--max-force",
        type=float,
        default=0.0,
        help="force saturation [N] (default 0: the device's limit)",
    )
    g.add_argument(
        "--velocity-limit",
        type=float,
        default=1.0,
        help="brake above this speed [m/s] (default 1; 0 disables)",
    )
    g.add_argument(
        "--no-instability-detector",
        action="store_true",
        help="do not stop on a growing oscillation",
    )
    g.add_argument(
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


def _run(args: argparse.Namespace) -> int:
    settings = LoopSettings(
        watchdog_s=args.watchdog,
        max_force_N=args.max_force,
        velocity_limit_m_s=args.velocity_limit,
        instability_detector=not args.no_instability_detector,
        fifo_priority=args.fifo,
        lock_memory=args.mlock,
        cpu=args.cpu,
    )
    with live_view(args, args.log) as log_path:
        result = run_spring_damper(
            args.device,
            args.K,
            args.B,
            args.f0,
            args.n,
            duration_s=args.duration,
            log_path=log_path,
            rate_hz=args.rate,
            clock=args.clock,
            gains=args.gains,
            unsafe=args.unsafe,
            settings=settings,
        )
    if args.json:
        print(json.dumps(result.summary, indent=2))
    else:
        print(result.report, end="")
        if result.log_path is not None:
            w = result.summary["log"]
            print(
                f"log: {result.log_path}: {w['records_written']} records, ring dropped "
                f"{w['ring_dropped']}, lost to disk errors {w['disk_lost_records']}"
                + (f" ({w['last_disk_error']})" if w["last_disk_error"] else "")
            )
    if result.reason == "interrupted":
        print("hapticrig run: interrupted; force zeroed, log closed", file=sys.stderr)
        return 130
    if result.reason not in ("completed", "stop requested"):
        print(f"hapticrig run: stopped: {result.message}", file=sys.stderr)
        return 1
    return 0
