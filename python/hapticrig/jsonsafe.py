"""One JSON-safe cleaner for every file hapticrig writes (results, model, tables).

JSON has no NaN or infinity and knows nothing of numpy: :func:`json_safe` turns
a value into one that :func:`json.dumps` writes as standard JSON, and
:func:`dumps` does both.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Mapping
from pathlib import PurePath
from typing import Any

import numpy as np

__all__ = ["dumps", "json_safe"]


def json_safe(obj: Any) -> Any:
    """``obj`` as plain JSON types: non-finite floats become ``None``.

    Floats (Python or numpy) that are NaN or infinite become ``None``; numpy
    scalars and arrays become Python numbers and lists; mappings get string keys;
    tuples and lists become lists; paths become strings; dataclasses and objects
    with a ``to_dict()`` method are converted through it. Anything else is
    returned unchanged (``json.dumps`` then raises on what it cannot write).

    Parameters
    ----------
    obj : object
        The value to clean (not modified).

    Returns
    -------
    object
        A structure of dict, list, str, int, float, bool and None.
    """
    if isinstance(obj, bool | np.bool_):
        return bool(obj)
    if isinstance(obj, float | np.floating):
        x = float(obj)
        return x if math.isfinite(x) else None
    if isinstance(obj, int | np.integer):
        return int(obj)
    if obj is None or isinstance(obj, str):
        return obj
    if isinstance(obj, Mapping):
        return {str(k): json_safe(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [json_safe(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return json_safe(obj.tolist())
    if isinstance(obj, PurePath):
        return str(obj)
    to_dict = getattr(obj, "to_dict", None)
    if callable(to_dict):
        return json_safe(to_dict())
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return json_safe(dataclasses.asdict(obj))
    return obj


def dumps(obj: Any, **kwargs: Any) -> str:
    """``json.dumps(json_safe(obj), allow_nan=False, **kwargs)``: always standard JSON."""
    return json.dumps(json_safe(obj), allow_nan=False, **kwargs)
