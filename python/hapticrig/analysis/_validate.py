"""Input checks shared by the analysis modules (private)."""

from __future__ import annotations

import math
from typing import Any

__all__: list[str] = []


def finite(value: Any, name: str, unit: str) -> float:
    """``value`` as a float; ValueError naming it if it is not a finite number."""
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a finite number, got {value!r} {unit}") from None
    if not math.isfinite(x):
        raise ValueError(f"{name} must be a finite number, got {x} {unit}")
    return x


def positive(value: Any, name: str, unit: str) -> float:
    x = finite(value, name, unit)
    if not x > 0.0:
        raise ValueError(f"{name} must be positive, got {x} {unit}")
    return x


def non_negative(value: Any, name: str, unit: str) -> float:
    x = finite(value, name, unit)
    if x < 0.0:
        raise ValueError(f"{name} must be non-negative, got {x} {unit}")
    return x


def filter_order(n: Any) -> int:
    """The low-pass filter order n (0 = no filter)."""
    try:
        x = float(n)
    except (TypeError, ValueError):
        raise ValueError(f"filter order n must be an integer >= 0, got {n!r}") from None
    if not math.isfinite(x) or x != int(x) or x < 0:
        raise ValueError(f"filter order n must be an integer >= 0 (0 = no filter), got {n!r}")
    return int(x)


def cutoff(f0: Any, n: int) -> float | None:
    """The cut-off f0 [Hz], or None when there is no filter (f0 None or n == 0)."""
    if f0 is None:
        if n > 0:
            raise ValueError(
                f"cut-off frequency f0 is required for filter order n = {n}; "
                "give f0 in Hz, or n = 0 for no filter"
            )
        return None
    x = finite(f0, "cut-off frequency f0", "Hz")
    if not x > 0.0:
        raise ValueError(
            f"cut-off frequency f0 must be positive, got {x} Hz (use n = 0 for no filter)"
        )
    return x if n > 0 else None


def delay_samples(td: float, T: float) -> int:
    """td/T as an int; ValueError when td is not a whole number of samples."""
    k = td / T
    kr = round(k)
    if abs(k - kr) > 1e-9 * max(1.0, k):
        raise ValueError(
            f"delay td = {td:g} s is not a whole number of samples of T = {T:g} s "
            f"(td/T = {k:g}); the discrete model needs td = k T, e.g. td = {kr * T:g} s"
        )
    return int(kr)


def model_params(model: Any) -> tuple[float, float, float, float, float, int]:
    """(m, b, c, delta, T, k) of a DeviceModel, re-validated (attributes are writable)."""
    m = positive(model.m, "mass m", "kg")
    b = non_negative(model.b, "viscous damping b", "Ns/m")
    c = non_negative(model.c, "Coulomb friction c", "N")
    delta = non_negative(model.delta, "quantization delta", "m")
    T = positive(model.T, "sample period T", "s")
    td = non_negative(model.td, "delay td", "s")
    return m, b, c, delta, T, delay_samples(td, T)
