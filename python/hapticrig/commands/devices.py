"""``hapticrig devices``: list the rigs attached over USB and their descriptions."""

from __future__ import annotations

import argparse
from dataclasses import asdict, dataclass

from .._core import RIG_USB_PID_HID, RIG_USB_PID_VENDOR, RIG_USB_VID, list_attached_rigs
from ..jsonsafe import dumps

__all__ = ["AttachedRig", "attached_rigs", "register"]


@dataclass(frozen=True)
class AttachedRig:
    """One rig found on the bus.

    Attributes
    ----------
    uri : str
        Device URI to pass to ``--device``, e.g. ``hid://1209:4852/EMU0001``.
    kind : str
        ``"hid"`` (hidraw, hidapi) or ``"usb"`` (vendor class, libusb).
    name, serial, firmware_version, path : str
        As the rig reports them; ``path`` is the hidraw node or the USB bus address.
    delta_m : float
        Encoder resolution Δ [m/count], exactly as x̂ = counts · Δ uses it; 0 if
        the rig could not be described.
    counts_per_m : float
        1/Δ [counts/m]; 0 if the rig could not be described.
    max_force_N : float
        Actuator clamp [N]; 0 if the rig could not be described.
    force_resolution_N : float
        Force of one command unit [N]; 0 if the rig could not be described.
    period_s : float
        Report period [s]; 0 if the rig could not be described.
    error : str
        Why the rig could not be opened or described, or ``""``.
    """

    uri: str
    kind: str
    name: str
    serial: str
    firmware_version: str
    delta_m: float
    counts_per_m: float
    max_force_N: float
    force_resolution_N: float
    period_s: float
    path: str
    error: str


def attached_rigs() -> tuple[list[AttachedRig], list[str]]:
    """Rigs attached now, and the transports that could not be searched.

    Returns
    -------
    rigs : list of AttachedRig
        Every rig found on either transport.
    problems : list of str
        One sentence per transport that could not be searched at all.
    """
    result = list_attached_rigs()
    rigs = [AttachedRig(**r) for r in result["rigs"]]
    return rigs, list(result["problems"])


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "devices",
        help="list attached rigs (hid://, usb://) and their descriptions",
        description="List the haptic rigs attached over USB (HID firmware through hidraw, "
        "vendor-class firmware through libusb) with the description each reports. "
        "The simulated device sim://MODEL is always available (see `hapticrig models`).",
        epilog="examples:\n  hapticrig devices\n  hapticrig devices --json",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    rigs, problems = attached_rigs()
    if args.json:
        print(dumps({"rigs": [asdict(r) for r in rigs], "problems": problems}, indent=2))
        return 0
    if not rigs:
        print(
            f"no rig attached (looked for hid://{RIG_USB_VID:04x}:{RIG_USB_PID_HID:04x} "
            f"and usb://{RIG_USB_VID:04x}:{RIG_USB_PID_VENDOR:04x}); "
            "sim://MODEL is always available"
        )
    for r in rigs:
        print(f"{r.uri}  {r.name}  ({r.path})")
        if r.error:
            print(f"  cannot describe: {r.error}")
        else:
            print(
                f"  serial {r.serial}, firmware {r.firmware_version}, "
                f"{r.counts_per_m:g} counts/m (delta = {r.delta_m:.6g} m), "
                f"max force {r.max_force_N:g} N in units of {r.force_resolution_N:g} N, "
                f"period {r.period_s * 1e3:g} ms"
            )
    for problem in problems:
        print(f"note: {problem}")
    return 0
