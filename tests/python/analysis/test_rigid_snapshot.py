"""With no plant elements every condition gives the rigid code's numbers.

data/rigid_snapshot.json holds the results of the analysis before it learnt the
plant elements of issue 14 (commit 1e58ede; rigid_snapshot.py wrote it): the
ZOH plant, uncoupled and coupled stability (21)/(22) with their characteristic
polynomials, passivity (13), quantization (45), limit cycles (52)/(53), the
describing-function prediction, classify and the effective impedance, on four
devices, five laws and two humans. The general plant must reproduce every one
to 1e-12 relative (vector entries relative to the vector's largest entry).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

from rigid_snapshot import compute

SNAPSHOT = Path(__file__).resolve().parent / "data" / "rigid_snapshot.json"
REL = 1e-12


def _numbers(x):
    """Flat list of the numbers in a leaf (a number, or a list of numbers / pairs)."""
    if isinstance(x, list):
        return [y for item in x for y in _numbers(item)]
    return [x]


def _close(a, b, scale: float) -> bool:
    if isinstance(a, str) or isinstance(b, str):
        return a == b  # "inf", "nan", region names
    if isinstance(a, bool) or isinstance(b, bool):
        return a == b
    if math.isnan(a) or math.isnan(b):
        return math.isnan(a) and math.isnan(b)
    return abs(a - b) <= REL * max(abs(a), abs(b), scale)


def _compare(path: str, new, old, bad: list[str]) -> None:
    if isinstance(old, dict):
        # fields added since (Classification.plant_notes) are empty for a rigid model
        assert set(old) <= set(new), path
        assert all(new[key] in ((), []) for key in set(new) - set(old)), path
        for key in old:
            _compare(f"{path}/{key}", new[key], old[key], bad)
        return
    xs, ys = _numbers(new), _numbers(old)
    if len(xs) != len(ys):
        bad.append(f"{path}: {len(xs)} values, snapshot has {len(ys)}")
        return
    finite = [abs(y) for y in ys if isinstance(y, float | int) and not isinstance(y, bool)]
    scale = max((y for y in finite if math.isfinite(y)), default=0.0)
    for i, (x, y) in enumerate(zip(xs, ys, strict=True)):
        if not _close(x, y, scale if isinstance(old, list) else 0.0):
            bad.append(f"{path}[{i}]: {x!r} != snapshot {y!r}")


def test_no_elements_reproduces_the_rigid_code_to_1e_12():
    old = json.loads(SNAPSHOT.read_text())["results"]
    new = json.loads(json.dumps(compute()["results"]))
    assert set(new) == set(old)
    bad: list[str] = []
    for key in old:
        _compare(key, new[key], old[key], bad)
    assert not bad, "\n".join(bad[:20])
