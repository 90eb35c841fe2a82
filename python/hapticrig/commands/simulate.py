"""``hapticrig simulate``: run the spring-damper law on a simulated device and
write the time histories."""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from ..control import SpringDamperLaw
from ..device import open_device
from ..sim import SimDevice, SimulationError, simulate

__all__ = ["register"]

COLUMNS = ("t", "x", "x_hat", "v_hat", "F_a", "F_h")

EPILOG = """examples:
  hapticrig simulate --device sim://phantom?td=0.005 --K 200 --B 0.5 --f0 30 --n 2 \\
      --duration 1 --impulse 0.005 --out run.npz
  hapticrig simulate --device "sim://phantom?delta=1.5e-3&c=0.05" --K 150 --out run.csv

columns (SI): t [s], x true position [m], x_hat quantized position [m],
v_hat velocity estimate [m/s] (NaN when B = 0), F_a actuator command [N],
F_h human force on the device [N]."""


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "simulate",
        help="simulate the virtual spring-damper on a simulated device",
        description="Render F = -(K x_hat + B H(z)^n D(z) x_hat) z^-k (Eq. 15) on a simulated "
        "device in lockstep and write t, x, x_hat, v_hat, F_a, F_h (npz or CSV by extension).",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "--device",
        default="sim://phantom",
        help="sim:// URI, model name or model file (default sim://phantom)",
    )
    p.add_argument("--K", type=float, required=True, help="virtual stiffness K [N/m]")
    p.add_argument("--B", type=float, default=0.0, help="virtual damping B [Ns/m] (default 0)")
    p.add_argument("--f0", type=float, default=100.0, help="low-pass cut-off f0 [Hz] (default 100)")
    p.add_argument("--n", type=int, default=1, help="low-pass filter order n (default 1)")
    p.add_argument("--k", type=int, default=0, help="software delay [samples] (default 0)")
    p.add_argument("--duration", type=float, default=10.0, help="simulated time [s] (default 10)")
    p.add_argument(
        "--impulse", type=float, default=0.0, help="force impulse at t = 0 [N s] (default 0)"
    )
    p.add_argument("--x0", type=float, default=None, help="initial position [m]")
    p.add_argument("--v0", type=float, default=None, help="initial velocity [m/s]")
    p.add_argument("--out", required=True, help="output file, .npz or .csv")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    out = Path(args.out)
    suffix = out.suffix.lower()
    if suffix not in (".npz", ".csv"):
        raise ValueError(f"--out must end in .npz or .csv, got '{args.out}'")
    device = open_device(args.device)
    if not isinstance(device, SimDevice):
        raise ValueError(f"--device must be a simulated device (sim://...), got '{args.device}'")
    law = SpringDamperLaw(K=args.K, B=args.B, f0=args.f0, n=args.n, k=args.k, T=device.model.T)
    try:
        result = simulate(
            device, law, args.duration, impulse_Ns=args.impulse, x0_m=args.x0, v0_m_s=args.v0
        )
        status = "ok"
    except SimulationError as exc:
        result = exc.partial
        status = f"stopped early: {exc}"
    finally:
        device.shutdown()
    columns = {name: getattr(result, name) for name in COLUMNS}
    if suffix == ".npz":
        np.savez(out, **columns)
    else:
        np.savetxt(
            out,
            np.column_stack([columns[c] for c in COLUMNS]),
            delimiter=",",
            header=",".join(COLUMNS),
            comments="",
            fmt="%.17g",
        )
    print(
        f"{args.device}: {law!r}, {result.t.size} samples over {result.t[-1]:.6g} s, "
        f"max |x| = {np.max(np.abs(result.x)):.6g} m, {status} -> {out}"
    )
    return 0 if status == "ok" else 1
