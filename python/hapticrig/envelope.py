"""The safe-gains envelope file (``gains.json``, schema ``hapticrig.gains_envelope/1``).

The envelope says which spring-damper gains (paper Eq. 15: stiffness K, damping B,
low-pass cut-off f0 and filter order n) the real-time loop may render on one device
model. ``hapticrig run`` refuses gains outside it unless ``--unsafe`` is given.

File layout (all SI units, names carry them)::

    {
      "schema": "hapticrig.gains_envelope/1",
      "device_model": {...},            # the DeviceModel dict (model.json contents)
      "model_hash": "sha256:<hex>",     # of the model's physical parameters, see model_hash()
      "device_serial": "SN1",           # optional: only the device with this serial
      "model_file": {"path": "calibration/rig/model.json", "hash": "sha256:<hex>"},
                                        # optional: the identified model file (its bytes)
      "criterion": "uncoupled stability (Eq. 22)",
      "margin": 0.8,                    # default fraction of the predicted limit allowed
      "regions": [
        {
          "name": "n2-f0_50-200",
          "n": 2,                       # filter order (exact match)
          "f0_Hz": [50.0, 200.0],       # closed interval of cut-off frequencies
          "B_Ns_per_m": [0.0, 1.0],     # closed interval of virtual damping
          "K_N_per_m": [0.0, 888.5],    # allowed stiffness = margin * min predicted K_max
          "margin": 0.8,
          "stability_limit_N_per_m": 1110.6,    # min predicted K_max over the cell
          "predictions": [{"B_Ns_per_m": .., "f0_Hz": .., "K_max_N_per_m": ..}, ...]
        }
      ],
      "provenance": {"tool": .., "created_utc": .., "method": .., ...}
    }

Gains are inside the envelope when some region has the same ``n``, contains ``f0``
and ``B``, and ``K_N_per_m[0] <= K <= K_N_per_m[1]``. A region's K limit must come
from a prediction evaluated over the whole cell (:func:`build_envelope` takes the
minimum of ``hapticrig.analysis.uncoupled_k_max`` over a grid including the corners).
The envelope binds to a device the way a rig identifies itself: by the
**serial** the device reports (a rig's, or a simulated device's ``SIM-...``
serial, which names its plant) and by the **model** the user identified on it:
``model_hash`` is the SHA-256 of the canonical JSON (sorted keys, no spaces) of
``{m_kg, b_Ns_per_m, c_N, delta_m, T_s, td_s, max_force_N}`` and ``model_file``
the SHA-256 of the model file's bytes. A model identified by ``hapticrig
identify`` records the device it was identified on, so :func:`build_envelope`
takes ``device_serial`` from it by default. :func:`check_device` checks a
connected device against the envelope from its description (serial) and, when
the user names one, the model file; it never asks the device for its model (a
rig has none, and a simulated device does not tell), so identify ->
export-gains -> ``run --gains`` works on ``sim://`` exactly as on ``hid://``.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from ._core import DeviceModel

__all__ = [
    "SCHEMA",
    "EnvelopeCheck",
    "EnvelopeError",
    "GainsOutsideEnvelope",
    "build_envelope",
    "check_device",
    "check_gains",
    "load_envelope",
    "model_file_hash",
    "model_hash",
    "model_serial",
    "save_envelope",
]

SCHEMA = "hapticrig.gains_envelope/1"
_PHYSICAL = ("m_kg", "b_Ns_per_m", "c_N", "delta_m", "T_s", "td_s", "max_force_N")


class EnvelopeError(ValueError):
    """The envelope file is malformed (the message names the field)."""


class GainsOutsideEnvelope(ValueError):
    """The requested gains are outside the safe-gains envelope."""


def _model_dict(model: Any) -> dict[str, Any]:
    return model if isinstance(model, dict) else model.to_dict()


def model_hash(model: Any) -> str:
    """``"sha256:<hex>"`` of a model's physical parameters (DeviceModel or its dict)."""
    d = _model_dict(model)
    physical = {k: float(d.get(k, 0.0)) for k in _PHYSICAL}
    text = json.dumps(physical, sort_keys=True, separators=(",", ":"))
    return "sha256:" + hashlib.sha256(text.encode()).hexdigest()


def model_file_hash(path: str | os.PathLike[str]) -> str:
    """``"sha256:<hex>"`` of a model file's bytes."""
    return "sha256:" + hashlib.sha256(Path(path).read_bytes()).hexdigest()


def model_serial(model: Any) -> str | None:
    """The serial of the device a model was identified on (its provenance), or None."""
    d = _model_dict(model)
    prov = d.get("provenance")
    device = prov.get("device") if isinstance(prov, dict) else None
    serial = device.get("serial") if isinstance(device, dict) else None
    return serial if isinstance(serial, str) and serial else None


def _is_number(x: Any) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool)


def _interval(region: dict[str, Any], key: str, where: str, floor: float) -> tuple[float, float]:
    """``region[key]`` as a finite ``[low, high]`` with ``floor <= low <= high``.

    ``floor`` is exclusive for cut-off frequencies (``f0_Hz``), inclusive otherwise.
    """
    value = region.get(key)
    if (
        not isinstance(value, list)
        or len(value) != 2
        or not all(_is_number(x) and math.isfinite(x) for x in value)
        or not value[0] <= value[1]
    ):
        raise EnvelopeError(
            f"{where}: '{key}' must be [low, high] of finite numbers with low <= high, "
            f"got {value!r}"
        )
    low = float(value[0])
    if low < floor or (key == "f0_Hz" and low <= floor):
        bound = f"> {floor:g}" if key == "f0_Hz" else f">= {floor:g}"
        raise EnvelopeError(f"{where}: '{key}' low end must be {bound}, got {value!r}")
    return low, float(value[1])


def load_envelope(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Read and validate an envelope file.

    Raises
    ------
    FileNotFoundError
        If ``path`` does not exist.
    EnvelopeError
        If the schema, a region field or the model hash is wrong.
    """
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise EnvelopeError(f"{path}: not valid JSON: {exc}") from exc
    if not isinstance(data, dict):
        raise EnvelopeError(f"{path}: an envelope must be a JSON object")
    if data.get("schema") != SCHEMA:
        raise EnvelopeError(f"{path}: schema must be '{SCHEMA}', got {data.get('schema')!r}")
    if not isinstance(data.get("device_model"), dict):
        raise EnvelopeError(f"{path}: 'device_model' must be the model dict")
    try:
        DeviceModel.from_dict(data["device_model"])
    except ValueError as exc:
        raise EnvelopeError(f"{path}: device_model is not a valid device model: {exc}") from exc
    try:
        expected_hash = model_hash(data["device_model"])
    except (TypeError, ValueError) as exc:
        raise EnvelopeError(
            f"{path}: device_model: a physical field is not a number ({exc})"
        ) from exc
    if data.get("model_hash") != expected_hash:
        raise EnvelopeError(
            f"{path}: model_hash {data.get('model_hash')!r} does not match its device_model "
            f"({expected_hash}); the file was edited or is corrupt"
        )
    serial = data.get("device_serial")
    if serial is not None and not isinstance(serial, str):
        raise EnvelopeError(f"{path}: 'device_serial' must be a string, got {serial!r}")
    mf = data.get("model_file")
    if mf is not None and not (
        isinstance(mf, dict)
        and isinstance(mf.get("path"), str)
        and isinstance(mf.get("hash"), str)
        and mf["hash"].startswith("sha256:")
    ):
        raise EnvelopeError(
            f'{path}: \'model_file\' must be {{"path": str, "hash": "sha256:<hex>"}}, got {mf!r}'
        )
    regions = data.get("regions")
    if not isinstance(regions, list) or not regions:
        raise EnvelopeError(f"{path}: 'regions' must be a non-empty list")
    for i, r in enumerate(regions):
        where = f"{path}: regions[{i}]"
        if not isinstance(r, dict):
            raise EnvelopeError(f"{where} must be an object, got {r!r}")
        n = r.get("n")
        if not isinstance(n, int) or isinstance(n, bool) or n < 0:
            raise EnvelopeError(f"{where}: 'n' must be an integer >= 0, got {n!r}")
        _interval(r, "f0_Hz", where, 0.0)
        _interval(r, "B_Ns_per_m", where, 0.0)
        _, k_hi = _interval(r, "K_N_per_m", where, 0.0)
        margin = r.get("margin", data.get("margin"))
        if not _is_number(margin) or not 0 < margin <= 1:
            raise EnvelopeError(f"{where}: 'margin' must be a number in (0, 1], got {margin!r}")
        limit = r.get("stability_limit_N_per_m")
        if limit is not None:
            if not _is_number(limit) or not math.isfinite(limit) or limit < 0:
                raise EnvelopeError(
                    f"{where}: 'stability_limit_N_per_m' must be a finite stiffness >= 0 "
                    f"[N/m], got {limit!r}"
                )
            if k_hi > limit:
                raise EnvelopeError(
                    f"{where}: 'K_N_per_m' allows up to {_fmt(k_hi)} N/m, above the region's "
                    f"own predicted stability limit {_fmt(limit)} N/m; rebuild the envelope "
                    "with `hapticrig export-gains` instead of editing it"
                )
        name = r.get("name", "")
        if not isinstance(name, str):
            raise EnvelopeError(f"{where}: 'name' must be a string, got {name!r}")
    data["_path"] = str(path)
    return data


@dataclass(frozen=True)
class EnvelopeCheck:
    """Result of checking gains against an envelope.

    Attributes
    ----------
    inside : bool
        True when the gains (and the device model, if known) are allowed.
    violations : list of str
        One sentence per exceeded limit (empty when inside).
    region : str or None
        Name of the region the gains fall in (None if none matched).
    limit_K_N_per_m : float or None
        Allowed stiffness range top of that region [N/m].
    """

    inside: bool
    violations: list[str]
    region: str | None
    limit_K_N_per_m: float | None

    def to_dict(self) -> dict[str, Any]:
        """Plain dict (for the log header)."""
        return dict(self.__dict__)


def _fmt(x: float) -> str:
    return f"{x:.6g}"


def check_device(
    envelope: dict[str, Any],
    description: dict[str, Any],
    *,
    model: Any | None = None,
) -> list[str]:
    """Violations of the envelope's binding by a connected device (empty: bound).

    Parameters
    ----------
    envelope : dict
        A loaded envelope.
    description : dict
        The opened device's description (``serial``, ``uri``, ...): the
        envelope's ``device_serial``, if any, must be its serial.
    model : DeviceModel, dict or path-like, optional
        The model the user names for this run (e.g. ``#model=FILE``): it must
        be the envelope's (same ``model_hash``; a file must also have the
        envelope's ``model_file`` hash when the envelope records one).

    Returns
    -------
    list of str
        One sentence per violation, naming both sides.
    """
    out: list[str] = []
    env_serial = envelope.get("device_serial")
    serial = description.get("serial") or ""
    if env_serial and serial != env_serial:
        out.append(
            f"the envelope is for the device with serial '{env_serial}', not the connected "
            f"device {description.get('uri', '')} (serial '{serial}')"
        )
    if model is None:
        return out
    if isinstance(model, str | os.PathLike):
        recorded = envelope.get("model_file")
        if recorded is not None and model_file_hash(model) != recorded["hash"]:
            out.append(
                f"the envelope was exported from model file '{recorded['path']}' "
                f"({recorded['hash'][:19]}); '{os.fspath(model)}' "
                f"({model_file_hash(model)[:19]}) is another file or was re-identified: "
                "export the gains again"
            )
            return out
        model = DeviceModel.load(os.fspath(model))
    dm = _model_dict(model)
    if model_hash(dm) != envelope["model_hash"]:
        out.append(_model_mismatch(envelope, dm))
    return out


def _model_mismatch(envelope: dict[str, Any], dm: dict[str, Any]) -> str:
    env_model = envelope["device_model"]
    diffs = ", ".join(
        f"{k} {_fmt(float(env_model.get(k, 0.0)))} vs {_fmt(float(dm.get(k, 0.0)))}"
        for k in _PHYSICAL
        if float(env_model.get(k, 0.0)) != float(dm.get(k, 0.0))
    )
    return (
        f"the envelope is for device model '{env_model.get('name', '')}' "
        f"({envelope['model_hash'][:19]}), not the device's model "
        f"'{dm.get('name', '')}' ({model_hash(dm)[:19]}): {diffs} (envelope vs device)"
    )


def check_gains(
    envelope: dict[str, Any],
    K: float,
    B: float,
    f0: float,
    n: int,
    *,
    device_model: Any | None = None,
    device_serial: str | None = None,
) -> EnvelopeCheck:
    """Check gains K [N/m], B [Ns/m], f0 [Hz], n against a loaded envelope.

    ``device_model`` (DeviceModel or dict), when the user names the model the
    run is for, must have the envelope's model hash; a mismatch is a violation
    naming the fields that differ. When the envelope names a ``device_serial``, the
    connected device's ``device_serial`` must be that serial (a device that reports
    none is refused). :func:`check_device` is the same binding check from a
    device description.
    """
    violations: list[str] = []
    env_serial = envelope.get("device_serial")
    if env_serial and device_serial != env_serial:
        violations.append(
            f"the envelope is for the device with serial '{env_serial}', not the connected "
            f"device (serial '{device_serial or ''}')"
        )
    if device_model is not None:
        dm = _model_dict(device_model)
        if model_hash(dm) != envelope["model_hash"]:
            violations.append(_model_mismatch(envelope, dm))
    regions = envelope["regions"]
    same_n = [r for r in regions if r["n"] == n]
    if not same_n:
        orders = sorted({r["n"] for r in regions})
        violations.append(f"n = {n} is outside the envelope: it allows n in {orders}")
        return EnvelopeCheck(False, violations, None, None)
    with_f0 = [r for r in same_n if r["f0_Hz"][0] <= f0 <= r["f0_Hz"][1]]
    if not with_f0:
        spans = ", ".join(f"[{_fmt(r['f0_Hz'][0])}, {_fmt(r['f0_Hz'][1])}]" for r in same_n)
        violations.append(
            f"f0 = {_fmt(f0)} Hz is outside the envelope for n = {n}: allowed f0 in {spans} Hz"
        )
        return EnvelopeCheck(False, violations, None, None)
    cells = [r for r in with_f0 if r["B_Ns_per_m"][0] <= B <= r["B_Ns_per_m"][1]]
    if not cells:
        spans = ", ".join(
            f"[{_fmt(r['B_Ns_per_m'][0])}, {_fmt(r['B_Ns_per_m'][1])}]" for r in with_f0
        )
        violations.append(
            f"B = {_fmt(B)} Ns/m is outside the envelope for n = {n}, f0 = {_fmt(f0)} Hz: "
            f"allowed B in {spans} Ns/m"
        )
        return EnvelopeCheck(False, violations, None, None)
    # The most permissive matching region decides.
    best = max(cells, key=lambda r: r["K_N_per_m"][1])
    k_lo, k_hi = best["K_N_per_m"]
    margin = best.get("margin", envelope.get("margin"))
    name = best.get("name", "")
    if K > k_hi:
        limit = best.get("stability_limit_N_per_m")
        why = (
            f" (margin {_fmt(margin)} x predicted {envelope.get('criterion', 'stability')} "
            f"limit {_fmt(limit)} N/m)"
            if limit is not None
            else ""
        )
        violations.append(
            f"K = {_fmt(K)} N/m exceeds the envelope's limit {_fmt(k_hi)} N/m for region "
            f"'{name}' (n = {n}, f0 = {_fmt(f0)} Hz, B = {_fmt(B)} Ns/m){why}"
        )
    elif K < k_lo:
        violations.append(
            f"K = {_fmt(K)} N/m is below the envelope's lower limit {_fmt(k_lo)} N/m for "
            f"region '{name}'"
        )
    return EnvelopeCheck(not violations, violations, name, float(k_hi))


def build_envelope(
    model: Any,
    cells: Sequence[tuple[int, tuple[float, float], tuple[float, float]]],
    *,
    k_max: Callable[[Any, float, float, int], float],
    margin: float = 0.8,
    grid: int = 3,
    provenance: dict[str, Any] | None = None,
    criterion: str = "uncoupled stability (Eq. 22)",
    device_serial: str | None = None,
    model_file: str | os.PathLike[str] | None = None,
) -> dict[str, Any]:
    """Envelope with one region per cell ``(n, (f0_lo, f0_hi) [Hz], (B_lo, B_hi) [Ns/m])``.

    Each region's stiffness limit is ``margin`` times the minimum of
    ``k_max(model, B, f0, n)`` [N/m] over a ``grid`` x ``grid`` grid of the cell that
    includes its corners (e.g. ``hapticrig.analysis.uncoupled_k_max``). With
    ``device_serial`` the envelope applies to that one device only; by default it
    is the serial of the device the model was identified on
    (:func:`model_serial`), none for a hand-written model. ``model_file`` (the
    identified model's file) is recorded with the hash of its bytes.
    """
    if not 0 < margin <= 1:
        raise ValueError(f"margin must be in (0, 1], got {margin}")
    if grid < 2:
        raise ValueError(f"grid must be >= 2 points per axis to include the corners, got {grid}")
    regions = []
    for n, (f_lo, f_hi), (b_lo, b_hi) in cells:
        # The same rules load_envelope applies: never write a file it would refuse.
        if not all(math.isfinite(x) for x in (f_lo, f_hi, b_lo, b_hi)):
            raise ValueError(f"cell bounds must be finite, got f0 {f_lo}..{f_hi}, B {b_lo}..{b_hi}")
        if not 0 < f_lo <= f_hi:
            raise ValueError(f"cell f0 range must have 0 < low <= high [Hz], got {f_lo}..{f_hi}")
        if not 0 <= b_lo <= b_hi:
            raise ValueError(f"cell B range must have 0 <= low <= high [Ns/m], got {b_lo}..{b_hi}")
        preds = []
        for f0 in np.linspace(f_lo, f_hi, grid):
            for B in np.linspace(b_lo, b_hi, grid):
                kmax = float(k_max(model, float(B), float(f0), int(n)))
                if not (math.isfinite(kmax) and kmax >= 0.0):
                    raise ValueError(
                        f"the predicted K_max at n = {n}, f0 = {_fmt(float(f0))} Hz, "
                        f"B = {_fmt(float(B))} Ns/m is {kmax}: an envelope needs a finite "
                        "stiffness limit everywhere in a cell"
                    )
                preds.append({"B_Ns_per_m": float(B), "f0_Hz": float(f0), "K_max_N_per_m": kmax})
        limit = min(p["K_max_N_per_m"] for p in preds)
        regions.append(
            {
                "name": f"n{n}-f0_{_fmt(f_lo)}-{_fmt(f_hi)}-B_{_fmt(b_lo)}-{_fmt(b_hi)}",
                "n": int(n),
                "f0_Hz": [float(f_lo), float(f_hi)],
                "B_Ns_per_m": [float(b_lo), float(b_hi)],
                "K_N_per_m": [0.0, margin * limit],
                "margin": margin,
                "stability_limit_N_per_m": limit,
                "predictions": preds,
            }
        )
    prov = {
        "tool": "hapticrig.envelope.build_envelope",
        "method": getattr(k_max, "__module__", "") + "." + getattr(k_max, "__name__", "k_max"),
        "created_utc": datetime.now(UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "grid_points_per_axis": grid,
    }
    prov.update(provenance or {})
    md = _model_dict(model)
    serial = device_serial if device_serial is not None else model_serial(md)
    bound_file = (
        {"model_file": {"path": os.fspath(model_file), "hash": model_file_hash(model_file)}}
        if model_file is not None
        else {}
    )
    return {
        "schema": SCHEMA,
        "device_model": md,
        "model_hash": model_hash(md),
        **({"device_serial": serial} if serial else {}),
        **bound_file,
        "criterion": criterion,
        "margin": margin,
        "regions": regions,
        "provenance": prov,
    }


def save_envelope(envelope: dict[str, Any], path: str | os.PathLike[str]) -> None:
    """Write an envelope as indented JSON (without loader-private keys)."""
    data = {k: v for k, v in envelope.items() if not k.startswith("_")}
    Path(path).write_text(json.dumps(data, indent=2) + "\n")
