"""Fuzz target: the safe-gains envelope reader ``hapticrig.envelope.load_envelope``.

Contract checked on every input (see tests/fuzz/pyfuzz.py for how to run it):

- a malformed file raises ``EnvelopeError`` naming the file, never another exception;
- an accepted envelope bounds every gain it allows: its device model passes the
  model validator, each region has a whole filter order n >= 0 and finite
  [low, high] intervals of f0 > 0 Hz, B >= 0 Ns/m and K >= 0 N/m, a margin in (0, 1]
  and no stiffness above its own predicted stability limit;
- ``check_gains`` answers for every region without raising: gains at the middle of a
  region's cell are inside, a stiffness above the region's limit is outside.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from pyfuzz import FuzzFinding, contract_target, main  # noqa: E402


def _number(x: Any) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool)


def make_target() -> Callable[[bytes], None]:
    from hapticrig import DeviceModel
    from hapticrig.envelope import EnvelopeError, check_gains, load_envelope

    def check(envelope: dict[str, Any], _data: bytes) -> None:
        try:
            DeviceModel.from_dict(envelope["device_model"])
        except ValueError as exc:
            raise FuzzFinding(f"accepted an envelope for an invalid device model: {exc}") from exc
        for i, r in enumerate(envelope["regions"]):
            n = r["n"]
            if not isinstance(n, int) or isinstance(n, bool) or n < 0:
                raise FuzzFinding(f"regions[{i}]: accepted filter order n = {n!r}")
            lows = {"f0_Hz": 0.0, "B_Ns_per_m": 0.0, "K_N_per_m": 0.0}
            for key, floor in lows.items():
                lo, hi = r[key]
                if not (_number(lo) and _number(hi)) or not all(map(math.isfinite, (lo, hi))):
                    raise FuzzFinding(f"regions[{i}]: accepted {key} = {r[key]!r}")
                if lo < floor or (key == "f0_Hz" and lo <= 0.0) or lo > hi:
                    raise FuzzFinding(f"regions[{i}]: accepted {key} = {r[key]!r}")
            margin = r.get("margin", envelope.get("margin"))
            if not _number(margin) or not 0.0 < margin <= 1.0:
                raise FuzzFinding(f"regions[{i}]: accepted margin {margin!r}")
            limit = r.get("stability_limit_N_per_m")
            if limit is not None and (not _number(limit) or r["K_N_per_m"][1] > limit):
                raise FuzzFinding(
                    f"regions[{i}]: accepted K up to {r['K_N_per_m'][1]!r} N/m over the "
                    f"stability limit {limit!r} N/m"
                )
            f0 = 0.5 * (r["f0_Hz"][0] + r["f0_Hz"][1])
            B = 0.5 * (r["B_Ns_per_m"][0] + r["B_Ns_per_m"][1])
            k_lo, k_hi = r["K_N_per_m"]
            serial = envelope.get("device_serial")
            inside = check_gains(envelope, 0.5 * (k_lo + k_hi), B, f0, n, device_serial=serial)
            if not inside.inside:
                raise FuzzFinding(f"regions[{i}]: its own centre is refused: {inside.violations}")
            above = check_gains(envelope, 2.0 * k_hi + 1.0, B, f0, n, device_serial=serial)
            if above.inside and above.limit_K_N_per_m is not None:
                if 2.0 * k_hi + 1.0 <= above.limit_K_N_per_m:
                    continue  # another, stiffer region of the same cell allows it
                raise FuzzFinding(f"regions[{i}]: K above every limit is allowed")

    return contract_target(load_envelope, EnvelopeError, ".json", check)


if __name__ == "__main__":
    main(make_target)
