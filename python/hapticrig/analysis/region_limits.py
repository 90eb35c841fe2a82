"""The stiffness a region allows from K = 0 up: the limit an exported envelope enforces."""

from __future__ import annotations

import math
from typing import Any

from .regions import parse_region, region_sets

__all__ = ["region_k_limit"]


def region_k_limit(model: Any, B: float, f0: float | None, n: int, region: str = "B1") -> float:
    """Largest K [N/m] such that every 0 <= K' <= K is in ``region`` or a better one.

    For "Bq" that is the top of (uncoupled stable) ∩ (quantization region <= q)
    starting at K = 0; for "Aq" the sampled-data passivity interval caps it too.
    The envelope of a region therefore allows the region and everything safer.

    Parameters
    ----------
    model : DeviceModel
        The device (m, b, c, Δ, T, t_d).
    B : float
        Virtual damping [Ns/m].
    f0 : float or None
        Velocity-filter cut-off [Hz]; None (or n = 0) for no filter.
    n : int
        Filter order (0 = no filter).
    region : str
        "A1".."A4" or "B1".."B4" (optionally with a convention suffix, see
        :func:`~hapticrig.analysis.regions.parse_region`).

    Returns
    -------
    float
        The limit [N/m]; 0 when K = 0 itself is outside the region.

    Raises
    ------
    ValueError
        For C regions (unstable: nothing to export) or a malformed name.
    """
    stab, quant, conv = parse_region(region)
    if stab == "C":
        raise ValueError(f"region {region!r} is uncoupled-unstable; export A1..A4 or B1..B4")
    sets = region_sets(model, B, f0, n, convention=conv, need_passive=(stab == "A"))
    allowed = [sets.stable]
    if quant < 4:
        allowed.append({1: sets.q1, 2: sets.q_malicious_free, 3: sets.q_uncoupled_free}[quant])
    if stab == "A":
        allowed.append(sets.passive)
    top = math.inf
    for intervals in allowed:
        first = next((iv for iv in intervals if iv[0] <= 0.0 <= iv[1]), None)
        if first is None:
            return 0.0
        top = min(top, first[1])
    return float(top)
