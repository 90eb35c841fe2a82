"""The one JSON-safe cleaner (python/hapticrig/jsonsafe.py)."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from hapticrig.jsonsafe import dumps, json_safe


@dataclass
class _Point:
    x: float
    tags: tuple[str, ...]


def test_non_finite_numbers_become_null_at_any_depth_and_numpy_becomes_python() -> None:
    value = {
        1: [math.nan, (np.float64(math.inf), np.float32(2.5))],
        "arr": np.array([1.0, np.nan]),
        "i": np.int64(7),
        "b": np.bool_(True),
        "p": Path("/tmp/x"),
        "d": _Point(-math.inf, ("a",)),
    }
    out = json_safe(value)
    assert out == {
        "1": [None, [None, 2.5]],
        "arr": [1.0, None],
        "i": 7,
        "b": True,
        "p": "/tmp/x",
        "d": {"x": None, "tags": ["a"]},
    }
    assert type(out["i"]) is int and type(out["b"]) is bool
    assert json.loads(dumps(value)) == out


def test_dumps_refuses_what_json_cannot_hold() -> None:
    with pytest.raises(TypeError, match="not JSON serializable"):
        dumps({"x": object()})
