"""The sweep specification (TOML): device axes, normalized axes, compute settings.

A spec names, for each device parameter, a value, a list or a range
``{start, stop, num, log}``; the sweep is the Cartesian product of all axes.
The ``[normalized]`` section offers the dimensionless groups of the boundary as
axes instead of the physical parameter they replace:

========  ==============  ===========================
key       group           replaces (computed from it)
========  ==============  ===========================
``bT_m``  b T / m         ``b = bT_m m / T``
``td_T``  t_d / T         ``td = td_T T``
``cT2_mdelta``  c T^2 / (m Delta)  ``c = cT2_mdelta m Delta / T^2``
========  ==============  ===========================

Example::

    [device]
    m = 0.25
    b = [0.2, 0.5, 1.0]
    c = 0.1
    delta = {start = 1e-6, stop = 1e-4, num = 20, log = true}
    T = [1e-3, 5e-4, 2.5e-4]
    td = [0.0, 1e-3, 3e-3]
    [compute]
    regions = ["A1", "B1", "B2"]
    search = "continuous"
    validate = false
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import tomllib
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from ..analysis import parse_region

__all__ = [
    "DEVICE_KEYS",
    "NORMALIZED_KEYS",
    "Axis",
    "ComputeSettings",
    "SweepSpec",
    "load_spec",
    "parse_spec",
]

#: Physical device parameters of a design point, with their units.
DEVICE_KEYS: dict[str, str] = {
    "m": "kg",
    "b": "Ns/m",
    "c": "N",
    "delta": "m",
    "T": "s",
    "td": "s",
}

#: Normalized axes: key -> (the physical key it replaces, description).
NORMALIZED_KEYS: dict[str, tuple[str, str]] = {
    "bT_m": ("b", "b T / m"),
    "td_T": ("td", "t_d / T"),
    "cT2_mdelta": ("c", "c T^2 / (m delta)"),
}

#: Reference device of ``ranges = "scaled"``: the paper's example (Section III-E).
REFERENCE_M_KG = 0.25
REFERENCE_T_S = 1e-3


class Axis(NamedTuple):
    """One swept (or fixed) parameter.

    Attributes
    ----------
    name : str
        A key of ``[device]`` or ``[normalized]``.
    values : numpy.ndarray
        Its values (SI units, or dimensionless for a normalized axis).
    log : bool
        True when the values are log-spaced (atlas axes are drawn logarithmic).
    section : str
        "device" or "normalized".
    """

    name: str
    values: np.ndarray
    log: bool
    section: str


class ComputeSettings(NamedTuple):
    """The ``[compute]`` section.

    Attributes
    ----------
    regions : tuple of str
        Regions whose stiffest gains are searched (default A1, B1, B2).
    search : str
        "continuous" (default) or "paper" (the Table I grid).
    validate : bool
        Also measure the uncoupled boundary at each optimum on the simulator.
    orders : tuple of int
        Filter orders searched (default 1-4).
    B_range : tuple of float
        Continuous search range of B [Ns/m] (default 0, 20), as ``hapticrig limits``.
    f0_range : tuple of float
        Continuous search range of f0 [Hz] (default 10, 500).
    ranges : str
        "physical": B_range, f0_range and the paper grid are the same for every point
        (as ``hapticrig limits``); "scaled": they are given for the reference device
        (m = 0.25 kg, T = 1 ms) and scaled to each point (B with m/T, f0 with 1/T), so
        the search is the same normalized problem everywhere. Default "physical",
        "scaled" when the spec has a ``[normalized]`` section.
    chunk_designs : int or None
        Normalized designs per task (None: chosen from the sweep's size).
    """

    regions: tuple[str, ...] = ("A1", "B1", "B2")
    search: str = "continuous"
    validate: bool = False
    orders: tuple[int, ...] = (1, 2, 3, 4)
    B_range: tuple[float, float] = (0.0, 20.0)
    f0_range: tuple[float, float] = (10.0, 500.0)
    ranges: str = "physical"
    chunk_designs: int | None = None


class SweepSpec(NamedTuple):
    """A parsed sweep specification.

    Attributes
    ----------
    axes : tuple of Axis
        Every parameter, in the spec's order (fixed ones have one value).
    compute : ComputeSettings
    source : dict
        The TOML document as read (kept in ``sweep.json``).
    """

    axes: tuple[Axis, ...]
    compute: ComputeSettings
    source: dict[str, Any]

    @property
    def n_points(self) -> int:
        """Number of design points (product of the axes' lengths)."""
        return int(math.prod(len(a.values) for a in self.axes))

    @property
    def swept(self) -> tuple[Axis, ...]:
        """The axes with more than one value."""
        return tuple(a for a in self.axes if len(a.values) > 1)

    def digest(self) -> str:
        """SHA-256 of the canonical JSON of the spec (identifies a sweep for resume)."""
        text = json.dumps(self.source, sort_keys=True, default=repr)
        return hashlib.sha256(text.encode()).hexdigest()

    def points(self) -> dict[str, np.ndarray]:
        """Every design point as physical columns m, b, c, delta, T, td (SI units).

        Points are in row-major product order of ``axes`` (the last axis varies fastest).
        """
        grids = np.meshgrid(*[a.values for a in self.axes], indexing="ij")
        cols = {a.name: g.ravel() for a, g in zip(self.axes, grids, strict=True)}
        m, T = cols["m"], cols["T"]
        delta = cols["delta"]
        out = {"m": m, "T": T, "delta": delta}
        out["b"] = cols["bT_m"] * m / T if "bT_m" in cols else cols["b"]
        out["td"] = cols["td_T"] * T if "td_T" in cols else cols["td"]
        out["c"] = cols["cT2_mdelta"] * m * delta / T**2 if "cT2_mdelta" in cols else cols["c"]
        return {k: np.asarray(out[k], dtype=float) for k in DEVICE_KEYS}


def _where(path: str | None) -> str:
    return f"{path}: " if path else ""


def _number(val: Any, what: str) -> float:
    if isinstance(val, bool) or not isinstance(val, int | float):
        raise ValueError(f"{what} must be a number, got {val!r}")
    x = float(val)
    if not math.isfinite(x):
        raise ValueError(f"{what} must be finite, got {val!r}")
    return x


def _axis(name: str, val: Any, section: str, unit: str) -> Axis:
    what = f"[{section}] {name}"
    if isinstance(val, dict):
        unknown = sorted(set(val) - {"start", "stop", "num", "log"})
        if unknown or not {"start", "stop", "num"} <= set(val):
            raise ValueError(
                f"{what}: a range is {{start, stop, num, log = true|false}}, got keys {sorted(val)}"
            )
        start = _number(val["start"], f"{what}.start")
        stop = _number(val["stop"], f"{what}.stop")
        num = val["num"]
        if isinstance(num, bool) or not isinstance(num, int) or num < 1:
            raise ValueError(f"{what}.num must be an integer >= 1, got {num!r}")
        log = val.get("log", False)
        if not isinstance(log, bool):
            raise ValueError(f"{what}.log must be true or false, got {log!r}")
        if log:
            if not (start > 0 and stop > 0):
                raise ValueError(
                    f"{what}: a log range needs start and stop > 0, got {start:g}, {stop:g} "
                    f"{unit}; use log = false for a range through zero"
                )
            values = np.geomspace(start, stop, num)
        else:
            values = np.linspace(start, stop, num)
    elif isinstance(val, list):
        if not val:
            raise ValueError(f"{what}: the list is empty; give at least one value [{unit}]")
        values = np.array([_number(x, f"{what}[{i}]") for i, x in enumerate(val)])
        log = False
        if len(values) > 2 and np.all(values > 0):
            r = values[1:] / values[:-1]
            log = bool(np.allclose(r, r[0], rtol=1e-6) and not np.isclose(r[0], 1.0))
    else:
        values = np.array([_number(val, what)])
        log = False
    if len(np.unique(values)) != len(values):
        raise ValueError(f"{what}: repeated values {values.tolist()}; each value once")
    return Axis(name, values, bool(log), section)


def _check_range(ax: Axis, lo: float, lo_open: bool, unit: str) -> None:
    bad = ax.values[(ax.values <= lo) if lo_open else (ax.values < lo)]
    if bad.size:
        rel = ">" if lo_open else ">="
        raise ValueError(
            f"[{ax.section}] {ax.name} must be {rel} {lo:g} {unit}, got {bad[0]:g}; "
            "fix the value or the range"
        )


def _compute(doc: dict[str, Any], normalized: bool) -> ComputeSettings:
    sec = doc.get("compute", {})
    if not isinstance(sec, dict):
        raise ValueError("[compute] must be a table")
    known = set(ComputeSettings._fields)
    unknown = sorted(set(sec) - known)
    if unknown:
        raise ValueError(f"[compute]: unknown keys {unknown}; known keys are {sorted(known)}")
    d = ComputeSettings()._asdict()
    d["ranges"] = "scaled" if normalized else "physical"
    if "regions" in sec:
        regs = sec["regions"]
        if not isinstance(regs, list) or not regs or not all(isinstance(r, str) for r in regs):
            raise ValueError(f"[compute] regions must be a list of region names, got {regs!r}")
        for r in regs:
            try:
                parse_region(r)
            except ValueError as exc:
                raise ValueError(f"[compute] regions: {exc}") from None
        if len(set(regs)) != len(regs):
            raise ValueError(f"[compute] regions: repeated names in {regs}")
        d["regions"] = tuple(regs)
    if "search" in sec:
        if sec["search"] not in ("continuous", "paper"):
            raise ValueError(
                f'[compute] search must be "continuous" or "paper", got {sec["search"]!r}'
            )
        d["search"] = sec["search"]
    if "validate" in sec:
        if not isinstance(sec["validate"], bool):
            raise ValueError(f"[compute] validate must be true or false, got {sec['validate']!r}")
        d["validate"] = sec["validate"]
    if "orders" in sec:
        o = sec["orders"]
        if (
            not isinstance(o, list)
            or not o
            or not all(isinstance(n, int) and not isinstance(n, bool) and n >= 1 for n in o)
        ):
            raise ValueError(f"[compute] orders must be a list of filter orders >= 1, got {o!r}")
        d["orders"] = tuple(sorted(set(o)))
    for key, unit in (("B_range", "Ns/m"), ("f0_range", "Hz")):
        if key in sec:
            r = sec[key]
            if not isinstance(r, list) or len(r) != 2:
                raise ValueError(f"[compute] {key} must be [lo, hi] in {unit}, got {r!r}")
            lo, hi = (_number(x, f"[compute] {key}") for x in r)
            if not hi > lo or (key == "f0_range" and lo <= 0) or (key == "B_range" and lo < 0):
                raise ValueError(
                    f"[compute] {key} must be [lo, hi] with hi > lo"
                    + (" > 0" if key == "f0_range" else " >= 0")
                    + f" {unit}, got {r!r}"
                )
            d[key] = (lo, hi)
    if "ranges" in sec:
        if sec["ranges"] not in ("physical", "scaled"):
            raise ValueError(
                f'[compute] ranges must be "physical" or "scaled", got {sec["ranges"]!r}'
            )
        d["ranges"] = sec["ranges"]
    if "chunk_designs" in sec:
        c = sec["chunk_designs"]
        if isinstance(c, bool) or not isinstance(c, int) or c < 1:
            raise ValueError(f"[compute] chunk_designs must be an integer >= 1, got {c!r}")
        d["chunk_designs"] = c
    return ComputeSettings(**d)


def parse_spec(doc: dict[str, Any], *, path: str | None = None) -> SweepSpec:
    """Check a spec document and build its axes.

    Parameters
    ----------
    doc : dict
        The TOML document (``[device]``, optional ``[normalized]``, ``[compute]``).
    path : str, optional
        File name used in error messages.

    Returns
    -------
    SweepSpec

    Raises
    ------
    ValueError
        A missing, unknown or out-of-range key; the message names it and the fix.
    """
    try:
        return _parse(doc)
    except ValueError as exc:
        raise ValueError(f"{_where(path)}{exc}") from None


def _parse(doc: dict[str, Any]) -> SweepSpec:
    unknown = sorted(set(doc) - {"device", "normalized", "compute"})
    if unknown:
        raise ValueError(
            f"unknown sections {unknown}; a sweep spec has [device], [normalized], [compute]"
        )
    dev = doc.get("device")
    if not isinstance(dev, dict):
        raise ValueError("the spec needs a [device] table (m, b, c, delta, T, td)")
    norm = doc.get("normalized", {})
    if not isinstance(norm, dict):
        raise ValueError("[normalized] must be a table")
    bad = sorted(set(dev) - set(DEVICE_KEYS))
    if bad:
        raise ValueError(f"[device]: unknown keys {bad}; known keys are {list(DEVICE_KEYS)}")
    bad = sorted(set(norm) - set(NORMALIZED_KEYS))
    if bad:
        raise ValueError(
            f"[normalized]: unknown keys {bad}; known keys are {list(NORMALIZED_KEYS)}"
        )
    replaced = {NORMALIZED_KEYS[k][0]: k for k in norm}
    both = sorted(set(replaced) & set(dev))
    if both:
        raise ValueError(
            f"[device] {both[0]} and [normalized] {replaced[both[0]]} both given; "
            f"{replaced[both[0]]} determines {both[0]}, remove one of them"
        )
    missing = [k for k in DEVICE_KEYS if k not in dev and k not in replaced]
    if missing:
        raise ValueError(
            f"[device]: missing {missing}; give each of m, b, c, delta, T, td "
            "(a value, a list or {start, stop, num, log}), or its [normalized] group"
        )
    axes: list[Axis] = []
    for key, val in dev.items():
        axes.append(_axis(key, val, "device", DEVICE_KEYS[key]))
    for key, val in norm.items():
        axes.append(_axis(key, val, "normalized", "(dimensionless)"))
    limits = {
        "m": (0.0, True, "kg"),
        "T": (0.0, True, "s"),
        "delta": (0.0, True, "m"),
        "b": (0.0, False, "Ns/m"),
        "c": (0.0, False, "N"),
        "td": (0.0, False, "s"),
        "bT_m": (0.0, False, ""),
        "td_T": (0.0, False, ""),
        "cT2_mdelta": (0.0, False, ""),
    }
    for ax in axes:
        lo, lo_open, unit = limits[ax.name]
        _check_range(ax, lo, lo_open, unit)
    compute = _compute(doc, normalized=bool(norm))
    return SweepSpec(tuple(axes), compute, doc)


def load_spec(path: str | os.PathLike[str]) -> SweepSpec:
    """Read and check a sweep spec TOML file.

    Raises
    ------
    FileNotFoundError
        If the file does not exist.
    ValueError
        Malformed TOML or a bad key; the message names the file.
    """
    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"sweep spec '{p}' does not exist")
    try:
        doc = tomllib.loads(p.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"{p}: not valid TOML: {exc}") from None
    return parse_spec(doc, path=str(p))
