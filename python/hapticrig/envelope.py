"""The safe-gains envelope file (``gains.json``, schema ``hapticrig.gains_envelope/2``).

The envelope says which spring-damper gains (paper Eq. 15: stiffness K, damping B,
low-pass cut-off f0 and filter order n) the real-time loop may render on one device
model. ``hapticrig run`` refuses gains outside it unless ``--unsafe`` is given.

File layout (all SI units, names carry them)::

    {
      "schema": "hapticrig.gains_envelope/2",
      "device_model": {...},            # the DeviceModel dict (model.json contents)
      "model_hash": "sha256:<hex>",     # of the model's physical parameters, see model_hash()
      "device_serial": "SN1",           # optional: only the device with this serial
      "model_file": {"path": "calibration/rig/model.json", "hash": "sha256:<hex>"},
                                        # optional: the identified model file (its bytes)
      "criterion": "uncoupled stability (Eq. 22)",
      "margin": 0.8,                    # default fraction of the basis limit allowed
      "limit_basis": {                  # /2: what each region's K limit is a fraction of
        "method": "margin", "margin": 0.8
        # or: "method": "confidence", "confidence": 0.99, "margin": 1.0,
        #     "uncertainty_method": "<name>", ... (draws, order statistic, see below)
      },
      "regions": [
        {
          "name": "n2-f0_50-200",
          "n": 2,                       # filter order (exact match)
          "f0_Hz": [50.0, 200.0],       # closed interval of cut-off frequencies
          "B_Ns_per_m": [0.0, 1.0],     # closed interval of virtual damping
          "K_N_per_m": [0.0, 888.5],    # allowed stiffness, see the rule below
          "margin": 0.8,
          "stability_limit_N_per_m": 1110.6,    # nominal model: bound of K_max over the cell
          "confident_limit_N_per_m": 1020.3,    # confidence basis only: K_max that holds
                                                # with probability P over the whole cell
          "certification": {            # /2: how stability_limit_N_per_m bounds the cell
            "method": "monotone",       # or "refined"
            "tolerance_rel": 0.0,       # bound >= (1 - tolerance_rel) * sampled minimum
            ...                         # method details (axes, evaluations), informative
          },
          "predictions": [{"B_Ns_per_m": .., "f0_Hz": .., "K_max_N_per_m": ..}, ...]
        }
      ],
      "recommended": {"K_N_per_m": .., "B_Ns_per_m": .., "f0_Hz": .., "n": ..,
                      "probability": 0.99, ...},      # optional, informative
      "provenance": {"tool": .., "created_utc": .., "method": .., ...}
    }

Validation rules (:func:`load_envelope`; the C++ reader applies the same ones):

- ``schema`` is ``hapticrig.gains_envelope/2`` or the older ``/1`` (still read: no
  ``limit_basis``, no ``certification``, only ``K_N_per_m[1] <=
  stability_limit_N_per_m`` when the limit is given). Anything else is refused.
- ``device_model`` is a valid model; ``model_hash`` matches it; ``device_serial`` is a
  string when present; ``model_file`` is ``{"path": str, "hash": "sha256:..."}``
  when present. ``regions`` is a non-empty list.
- Per region: ``n`` an integer >= 0; ``f0_Hz``, ``B_Ns_per_m``, ``K_N_per_m``
  finite ``[low, high]`` with low <= high, f0 low > 0, B and K low >= 0; ``margin``
  (the region's, else the top-level one) a number in (0, 1].
- ``/2`` only: ``limit_basis`` is an object whose ``method`` is ``"margin"`` or
  ``"confidence"``; its ``margin`` is a number in (0, 1]; with ``"confidence"``,
  ``confidence`` is a number in the open interval (0, 1) and ``uncertainty_method``
  a non-empty string. Every region has ``stability_limit_N_per_m`` (finite >= 0)
  and ``certification`` (an object with ``method`` ``"monotone"`` or
  ``"refined"`` and ``tolerance_rel`` a finite number >= 0); with the confidence
  basis every region also has ``confident_limit_N_per_m`` (finite >= 0). The
  region's **basis limit** is ``stability_limit_N_per_m`` (margin basis) or
  ``min(stability_limit_N_per_m, confident_limit_N_per_m)`` (confidence basis: never
  above what the nominal model allows), and ``K_N_per_m[1] <= min(basis limit,
  margin * basis limit * (1 + 1e-9))`` (the factor only absorbs the rounding of the
  product; K never exceeds the basis limit itself).

Certification methods (:func:`certify_cell`): ``"monotone"`` -- the limit is
monotone in B and in f0, each the same way, on every line of a 5 x 5 (or finer) grid
of the cell, so its minimum over the cell is taken at the corner both directions
point down to (``tolerance_rel`` 0); the test suite checks the claim on a 9 x 9 grid
and at random points of the cells it builds -- a numerical check over the cell, not
an analytic proof. ``"refined"`` -- a Lipschitz bound (every point is at least each
grid corner minus 1.25 x the steepest slope measured around it times the distance),
whose boxes below ``(1 - tolerance_rel)`` x the sampled minimum are split until none
is or the evaluation budget is spent; the tolerance reached (and ``converged``) is
what is recorded.

Gains are inside the envelope when some region has the same ``n``, contains ``f0``
and ``B``, and ``K_N_per_m[0] <= K <= K_N_per_m[1]``. The envelope binds to a
device the way a rig identifies itself: by the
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
from typing import Any, NamedTuple

import numpy as np

from ._core import DeviceModel

__all__ = [
    "CERTIFICATION_METHODS",
    "CellBound",
    "LIMIT_BASES",
    "SCHEMA",
    "SCHEMAS",
    "SCHEMA_V1",
    "EnvelopeCheck",
    "EnvelopeError",
    "GainsOutsideEnvelope",
    "build_envelope",
    "certify_cell",
    "check_device",
    "check_gains",
    "load_envelope",
    "model_file_hash",
    "model_hash",
    "model_serial",
    "save_envelope",
]

SCHEMA = "hapticrig.gains_envelope/2"
SCHEMA_V1 = "hapticrig.gains_envelope/1"
SCHEMAS = (SCHEMA, SCHEMA_V1)
LIMIT_BASES = ("margin", "confidence")
CERTIFICATION_METHODS = ("monotone", "refined")
#: relative slack of ``K_N_per_m[1] <= margin * basis limit`` (decimal round trip only)
K_LIMIT_RTOL = 1e-9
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


def _wide_int(text: str) -> int | float:
    v = int(text)
    # An integer beyond 64 bits is a double to the C++ reader (nlohmann::json): the same here.
    return v if -(2**63) <= v < 2**64 else float(text)


def _non_finite(x: Any, at: str = "") -> str | None:
    """Where in ``x`` a NaN or infinite number is (``regions[0].predictions[2].K``)."""
    if isinstance(x, float) and not math.isfinite(x):
        return at or "(top)"
    items = x.items() if isinstance(x, dict) else enumerate(x) if isinstance(x, list) else ()
    for k, v in items:
        found = _non_finite(v, f"{at}[{k}]" if isinstance(k, int) else f"{at}.{k}".lstrip("."))
        if found is not None:
            return found
    return None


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
        data = json.loads(path.read_text(), parse_int=_wide_int)
    except (ValueError, UnicodeDecodeError) as exc:  # JSONDecodeError is a ValueError
        raise EnvelopeError(f"{path}: not valid JSON: {exc}") from exc
    if not isinstance(data, dict):
        raise EnvelopeError(f"{path}: an envelope must be a JSON object")
    if data.get("schema") not in SCHEMAS:
        raise EnvelopeError(
            f"{path}: schema must be '{SCHEMA}' (or the older '{SCHEMA_V1}'), "
            f"got {data.get('schema')!r}"
        )
    v2 = data["schema"] == SCHEMA
    basis = _limit_basis(data, path) if v2 else None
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
        if basis is not None:
            _check_v2_region(r, where, basis, float(margin), k_hi)
        elif limit is not None:
            _stiffness(r, "stability_limit_N_per_m", where)
            if k_hi > limit:
                raise EnvelopeError(
                    f"{where}: 'K_N_per_m' allows up to {_fmt(k_hi)} N/m, above the region's "
                    f"own predicted stability limit {_fmt(limit)} N/m; rebuild the envelope "
                    "with `hapticrig export-gains` instead of editing it"
                )
        name = r.get("name", "")
        if not isinstance(name, str):
            raise EnvelopeError(f"{where}: 'name' must be a string, got {name!r}")
    # Strict JSON (RFC 8259) everywhere, as the C++ reader the loop enforces reads it.
    bad = _non_finite(data)
    if bad is not None:
        raise EnvelopeError(
            f"{path}: '{bad}' is not a finite number (NaN, Infinity or beyond a double); "
            "JSON has no such value: write a finite number"
        )
    data["_path"] = str(path)
    return data


def _stiffness(r: dict[str, Any], key: str, where: str) -> float:
    value = r.get(key)
    if not _is_number(value) or not math.isfinite(value) or value < 0:
        raise EnvelopeError(
            f"{where}: '{key}' must be a finite stiffness >= 0 [N/m], got {value!r}"
        )
    return float(value)


def _limit_basis(data: dict[str, Any], path: Path) -> dict[str, Any]:
    """The validated ``limit_basis`` of a ``/2`` envelope."""
    basis = data.get("limit_basis")
    if not isinstance(basis, dict) or basis.get("method") not in LIMIT_BASES:
        got = basis.get("method") if isinstance(basis, dict) else basis
        raise EnvelopeError(
            f"{path}: 'limit_basis' must be an object with 'method' one of "
            f"{list(LIMIT_BASES)}, got {got!r}"
        )
    margin = basis.get("margin")
    if not _is_number(margin) or not 0 < margin <= 1:
        raise EnvelopeError(
            f"{path}: limit_basis 'margin' must be a number in (0, 1], got {margin!r}"
        )
    if basis["method"] == "confidence":
        p = basis.get("confidence")
        if not _is_number(p) or not 0 < p < 1:
            raise EnvelopeError(
                f"{path}: limit_basis 'confidence' must be a probability in (0, 1), got {p!r}"
            )
        um = basis.get("uncertainty_method")
        if not isinstance(um, str) or not um:
            raise EnvelopeError(
                f"{path}: limit_basis 'uncertainty_method' must name the method, got {um!r}"
            )
    return basis


def _check_v2_region(
    r: dict[str, Any], where: str, basis: dict[str, Any], margin: float, k_hi: float
) -> None:
    """The ``/2`` rules of one region: certification, basis limits, K within them."""
    limit = _stiffness(r, "stability_limit_N_per_m", where)
    cert = r.get("certification")
    if not isinstance(cert, dict) or cert.get("method") not in CERTIFICATION_METHODS:
        got = cert.get("method") if isinstance(cert, dict) else cert
        raise EnvelopeError(
            f"{where}: 'certification' must be an object with 'method' one of "
            f"{list(CERTIFICATION_METHODS)}, got {got!r}"
        )
    tol = cert.get("tolerance_rel")
    if not _is_number(tol) or not math.isfinite(tol) or tol < 0:
        raise EnvelopeError(
            f"{where}: certification 'tolerance_rel' must be a finite number >= 0, got {tol!r}"
        )
    what = "predicted stability limit"
    if basis["method"] == "confidence":
        confident = _stiffness(r, "confident_limit_N_per_m", where)
        if confident < limit:
            limit = confident
            what = f"limit at confidence {_fmt(basis['confidence'])}"
    allowed = margin * limit
    if k_hi > min(limit, allowed * (1 + K_LIMIT_RTOL)):
        raise EnvelopeError(
            f"{where}: 'K_N_per_m' allows up to {_fmt(k_hi)} N/m, above margin "
            f"{_fmt(margin)} x the region's {what} {_fmt(limit)} N/m = {_fmt(allowed)} N/m; "
            "rebuild the envelope with `hapticrig export-gains` instead of editing it"
        )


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
        basis = envelope.get("limit_basis")
        basis = basis if isinstance(basis, dict) else {}  # a /1 file's stray key is ignored
        confident = best.get("confident_limit_N_per_m")
        if basis.get("method") == "confidence" and confident is not None:
            why = (
                f" (margin {_fmt(margin)} x the {envelope.get('criterion', 'stability')} "
                f"limit that holds with probability {_fmt(basis['confidence'])}, "
                f"{_fmt(min(confident, limit if limit is not None else confident))} N/m; "
                f"nominal {_fmt(limit)} N/m)"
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


class CellBound(NamedTuple):
    """A certified lower bound of a stiffness limit over one (f0, B) cell.

    Attributes
    ----------
    bound_N_per_m : float
        The limit holds at every point of the cell at or above this [N/m].
    sampled_min_N_per_m : float
        Smallest limit on the finest grid evaluated [N/m].
    method : str
        ``"monotone"`` or ``"refined"`` (see the module docstring).
    tolerance_rel : float
        ``1 - bound / sampled_min`` achieved (0 for a monotone cell).
    grid : int
        Points per axis of the finest grid evaluated.
    evaluations : int
        Limit evaluations spent on the cell.
    predictions : list of dict
        The grid ``{"B_Ns_per_m", "f0_Hz", "K_max_N_per_m"}`` of the first (coarse) level.
    detail : dict
        Method details recorded in the envelope (monotone directions, slopes).
    """

    bound_N_per_m: float
    sampled_min_N_per_m: float
    method: str
    tolerance_rel: float
    grid: int
    evaluations: int
    predictions: list[dict[str, float]]
    detail: dict[str, Any]


def _monotone_direction(values: np.ndarray, axis: int, rtol: float = 1e-9) -> str | None:
    """``"increasing"``/``"decreasing"``/``"constant"`` if every line along ``axis`` is
    monotone the same way (differences within ``rtol`` of the scale count as flat)."""
    d = np.diff(values, axis=axis)
    slack = rtol * max(1.0, float(np.max(np.abs(values))))
    up = bool(np.all(d >= -slack))
    down = bool(np.all(d <= slack))
    if up and down:
        return "constant"
    if up:
        return "increasing"
    if down:
        return "decreasing"
    return None


def certify_cell(
    k_max: Callable[[Any, float, float, int], float],
    model: Any,
    n: int,
    f0_range_Hz: tuple[float, float],
    B_range_Ns_per_m: tuple[float, float],
    *,
    grid: int = 3,
    tolerance_rel: float = 0.02,
    monotone_grid: int = 5,
    max_grid: int = 17,
    slope_safety: float = 1.25,
) -> CellBound:
    """Certify a lower bound of ``k_max(model, B, f0, n)`` [N/m] over a whole cell.

    The limit is evaluated on nested grids of the cell (``grid`` points per axis, then
    ``2 grid - 1``, ... up to ``max_grid``; each includes the corners and reuses the
    coarser points).

    * **monotone**: when on a ``monotone_grid`` x ``monotone_grid`` grid every line of
      constant f0 is monotone in B the same way and every line of constant B monotone
      in f0 the same way, the minimum over the cell is at the corner both directions
      point down to, and the bound is that corner's value (``tolerance_rel`` 0). The
      claim is checked densely over the cell by the test suite.
    * **refined**: otherwise each grid sub-cell is bounded from its four corners with a
      Lipschitz bound: with slopes at most ``slope_safety`` x the steepest measured on
      the sub-cell and its neighbours (per axis), each point is at least every
      corner's value minus the slopes times its distance to that corner; the minimum
      over the sub-cell of the largest of those four cones is the sub-cell's bound.
      Sub-cells whose bound is below ``(1 - tolerance_rel)`` x the sampled minimum are
      split in four (children keep the larger of the parent's slopes and their own)
      until none is or ``max_grid**2`` evaluations are spent (the achieved tolerance
      and ``converged`` are recorded; the bound is never negative). The bound is as
      good as the measured slope: the factor covers slopes steeper between grid
      points than on them.

    Parameters
    ----------
    k_max : callable
        ``k_max(model, B [Ns/m], f0 [Hz], n) -> K [N/m]``.
    model : DeviceModel
        The device.
    n : int
        Filter order.
    f0_range_Hz, B_range_Ns_per_m : (float, float)
        The cell [Hz], [Ns/m].
    grid : int
        Points per axis of the first grid (>= 2).
    tolerance_rel : float
        Target of ``1 - bound / sampled minimum`` for a refined cell.
    monotone_grid : int
        Points per axis on which monotonicity is checked (>= grid).
    max_grid : int
        Largest points per axis of the refinement.
    slope_safety : float
        Factor (>= 1) on the measured slopes of the Lipschitz bound.

    Returns
    -------
    CellBound

    Raises
    ------
    ValueError
        A limit that is not finite and >= 0 somewhere in the cell, or bad settings.
    """
    if grid < 2:
        raise ValueError(f"grid must be >= 2 points per axis to include the corners, got {grid}")
    if not tolerance_rel >= 0:
        raise ValueError(f"tolerance_rel must be >= 0, got {tolerance_rel}")
    if slope_safety < 1:
        raise ValueError(f"slope_safety must be >= 1, got {slope_safety}")
    (f_lo, f_hi), (b_lo, b_hi) = f0_range_Hz, B_range_Ns_per_m
    cache: dict[tuple[float, float], float] = {}

    def at(f0: float, B: float) -> float:
        key = (f0, B)
        if key not in cache:
            kmax = float(k_max(model, B, f0, int(n)))
            if not (math.isfinite(kmax) and kmax >= 0.0):
                raise ValueError(
                    f"the predicted K_max at n = {n}, f0 = {_fmt(f0)} Hz, B = {_fmt(B)} Ns/m "
                    f"is {kmax}: an envelope needs a finite stiffness limit everywhere in a cell"
                )
            cache[key] = kmax
        return cache[key]

    def level(g: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        fs = np.linspace(f_lo, f_hi, g)
        bs = np.linspace(b_lo, b_hi, g)
        vals = np.array([[at(float(f), float(b)) for b in bs] for f in fs])
        return fs, bs, vals

    fs, bs, vals = level(grid)
    predictions = [
        {"B_Ns_per_m": float(b), "f0_Hz": float(f), "K_max_N_per_m": float(vals[i, j])}
        for i, f in enumerate(fs)
        for j, b in enumerate(bs)
    ]
    g = grid
    while g < monotone_grid:
        g = 2 * g - 1
    fs, bs, vals = level(g)
    dir_b = _monotone_direction(vals, axis=1) if b_hi > b_lo else "constant"
    dir_f = _monotone_direction(vals, axis=0) if f_hi > f_lo else "constant"
    sampled = float(vals.min())
    if dir_b is not None and dir_f is not None:
        i = -1 if dir_f == "decreasing" else 0
        j = -1 if dir_b == "decreasing" else 0
        corner = float(vals[i, j])
        return CellBound(
            corner,
            sampled,
            "monotone",
            0.0,
            g,
            len(cache),
            predictions,
            {
                "B": dir_b,
                "f0": dir_f,
                "checked_grid": g,
                "corner": {"f0_Hz": float(fs[i]), "B_Ns_per_m": float(bs[j])},
            },
        )
    bound, sampled, boxes, slopes, converged = _refine(
        at, lambda: len(cache), fs, bs, vals, slope_safety, tolerance_rel, max_grid * max_grid
    )
    gap = 0.0 if sampled <= 0 else 1.0 - bound / sampled
    return CellBound(
        bound,
        sampled,
        "refined",
        float(max(gap, 0.0)),
        g,
        len(cache),
        predictions,
        {
            "slope_safety": slope_safety,
            "max_slope_N_per_m_per_Ns_per_m": slopes[0],
            "max_slope_N_per_m_per_Hz": slopes[1],
            "target_tolerance_rel": tolerance_rel,
            "boxes": boxes,
            "converged": converged,
            "max_evaluations": max_grid * max_grid,
        },
    )


def _grid_slopes(fs: np.ndarray, bs: np.ndarray, vals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per sub-cell of a uniform grid: the steepest |secant| along B and along f0 on
    its edges and those of its 3 x 3 neighbourhood ([N/m per Ns/m], [N/m per Hz])."""
    nf, nb = vals.shape[0] - 1, vals.shape[1] - 1
    hb = float(bs[1] - bs[0]) if nb > 0 else 0.0
    hf = float(fs[1] - fs[0]) if nf > 0 else 0.0
    sb = np.abs(np.diff(vals, axis=1)) / hb if hb > 0 else np.zeros((nf + 1, max(nb, 1)))
    sf = np.abs(np.diff(vals, axis=0)) / hf if hf > 0 else np.zeros((max(nf, 1), nb + 1))
    cb = np.maximum(sb[:-1, :], sb[1:, :]) if hb > 0 and nf > 0 else np.zeros((nf, nb))
    cf = np.maximum(sf[:, :-1], sf[:, 1:]) if hf > 0 and nb > 0 else np.zeros((nf, nb))

    def neighbourhood_max(a: np.ndarray) -> np.ndarray:
        p = np.pad(a, 1, mode="edge")
        return np.max(
            [
                p[1 + di : 1 + di + nf, 1 + dj : 1 + dj + nb]
                for di in (-1, 0, 1)
                for dj in (-1, 0, 1)
            ],
            axis=0,
        )

    return neighbourhood_max(cb), neighbourhood_max(cf)


_LATTICE = 17


def _cone_bounds(corners: np.ndarray, across_b: np.ndarray, across_f: np.ndarray) -> np.ndarray:
    """Lower bounds of boxes from their corner values and slope bounds.

    ``corners[:, (v00, v01, v10, v11)]`` at (f_lo, B_lo), (f_lo, B_hi), (f_hi, B_lo),
    (f_hi, B_hi); ``across_b``/``across_f`` the slope bound times the box's width along
    B / f0 [N/m]. Every point is at least each corner's value minus those times its
    fractional distance to it (a cone per corner); the largest of the four cones is a
    lower bound, minimised on a lattice of the box less its variation between lattice
    points.
    """
    u = np.linspace(0.0, 1.0, _LATTICE)
    uf, ub = np.meshgrid(u, u, indexing="ij")
    Lb = across_b[:, None, None]
    Lf = across_f[:, None, None]
    offsets = ((0.0, 0.0), (0.0, 1.0), (1.0, 0.0), (1.0, 1.0))  # (f, B) per corner
    cones = [
        corners[:, c, None, None] - Lb * np.abs(ub - ob) - Lf * np.abs(uf - of)
        for c, (of, ob) in enumerate(offsets)
    ]
    lattice_min = np.max(cones, axis=0).min(axis=(-2, -1))
    return lattice_min - 0.5 * (across_b + across_f) / (_LATTICE - 1)


def _refine(
    at: Callable[[float, float], float],
    count: Callable[[], int],
    fs: np.ndarray,
    bs: np.ndarray,
    vals: np.ndarray,
    safety: float,
    tolerance_rel: float,
    max_evaluations: int,
) -> tuple[float, float, int, tuple[float, float], bool]:
    """Adaptive Lipschitz bound of a cell from a uniform grid of it.

    Each box starts with the slopes measured around it on the grid (its neighbourhood);
    a box whose bound is below ``(1 - tolerance_rel)`` x the smallest value seen is
    split in four, each child keeping the larger of its parent's slopes and its own
    edges' secants, until no box is below or ``max_evaluations`` limits have been
    spent (``count()`` is the number of distinct evaluations so far). Returns (bound,
    sampled minimum, boxes, steepest slopes, whether the tolerance was reached).
    """
    lb, lf = _grid_slopes(fs, bs, vals)
    boxes = [
        (float(fs[i]), float(fs[i + 1]), float(bs[j]), float(bs[j + 1]), lb[i, j], lf[i, j])
        for i in range(len(fs) - 1)
        for j in range(len(bs) - 1)
    ]
    sampled = float(vals.min())
    steepest = [float(lb.max(initial=0.0)), float(lf.max(initial=0.0))]
    while True:
        corners = np.array(
            [[at(f0, b0), at(f0, b1), at(f1, b0), at(f1, b1)] for f0, f1, b0, b1, _, _ in boxes]
        )
        sampled = min(sampled, float(corners.min()))
        widths = np.array([[b1 - b0, f1 - f0] for f0, f1, b0, b1, _, _ in boxes])
        slope = np.array([[sb, sf] for *_, sb, sf in boxes])
        bounds = _cone_bounds(
            corners, safety * slope[:, 0] * widths[:, 0], safety * slope[:, 1] * widths[:, 1]
        )
        low = bounds < (1.0 - tolerance_rel) * sampled
        if not low.any() or count() + 5 * int(low.sum()) > max_evaluations:
            bound = max(0.0, float(bounds.min()))
            return bound, sampled, len(boxes), (steepest[0], steepest[1]), not low.any()
        keep = [bx for bx, lo in zip(boxes, low, strict=True) if not lo]
        for f0, f1, b0, b1, sb, sf in (bx for bx, lo in zip(boxes, low, strict=True) if lo):
            fm, bm = 0.5 * (f0 + f1), 0.5 * (b0 + b1)
            for cf0, cf1 in ((f0, fm), (fm, f1)):
                for cb0, cb1 in ((b0, bm), (bm, b1)):
                    v00, v01, v10, v11 = at(cf0, cb0), at(cf0, cb1), at(cf1, cb0), at(cf1, cb1)
                    hb, hf = cb1 - cb0, cf1 - cf0
                    own_b = max(abs(v01 - v00), abs(v11 - v10)) / hb if hb > 0 else 0.0
                    own_f = max(abs(v10 - v00), abs(v11 - v01)) / hf if hf > 0 else 0.0
                    keep.append((cf0, cf1, cb0, cb1, max(sb, own_b), max(sf, own_f)))
                    steepest = [max(steepest[0], own_b), max(steepest[1], own_f)]
        boxes = keep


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
    tolerance_rel: float = 0.02,
    confident_k_max: Callable[[Any, float, float, int], float] | None = None,
    confidence: dict[str, Any] | None = None,
    confident_max_grid: int = 9,
) -> dict[str, Any]:
    """Envelope with one region per cell ``(n, (f0_lo, f0_hi) [Hz], (B_lo, B_hi) [Ns/m])``.

    Each region's ``stability_limit_N_per_m`` is a bound of ``k_max(model, B, f0, n)``
    [N/m] over the whole cell certified by :func:`certify_cell` (monotone, or refined
    to ``tolerance_rel``), starting from a ``grid`` x ``grid`` grid that includes the
    corners (e.g. ``hapticrig.analysis.uncoupled_k_max``).

    With the margin basis (default) the allowed stiffness is ``margin`` times it. With
    ``confident_k_max`` (the limit that holds with a probability over the model's
    uncertainty, e.g. from :func:`hapticrig.analysis.uncertainty.confident_k_max`) and
    ``confidence`` (the ``limit_basis`` members: ``confidence``, ``uncertainty_method``
    and details), each region also gets ``confident_limit_N_per_m``, certified over
    the cell the same way, and the allowed stiffness is ``margin`` times the smaller of
    the two limits. A confident limit costs many exact evaluations, so its refinement
    stops at ``confident_max_grid`` points per axis (the tolerance reached is recorded
    in ``confident_certification``; the bound stays a bound, only looser).

    With ``device_serial`` the envelope applies to that one device only; by default it
    is the serial of the device the model was identified on (:func:`model_serial`),
    none for a hand-written model. ``model_file`` (the identified model's file) is
    recorded with the hash of its bytes.
    """
    if not 0 < margin <= 1:
        raise ValueError(f"margin must be in (0, 1], got {margin}")
    if grid < 2:
        raise ValueError(f"grid must be >= 2 points per axis to include the corners, got {grid}")
    if (confident_k_max is None) != (confidence is None):
        raise ValueError("confident_k_max and confidence are given together or not at all")
    if confidence is not None:
        p = confidence.get("confidence")
        if not (_is_number(p) and 0 < p < 1):
            raise ValueError(f"confidence must be a probability in (0, 1), got {p!r}")
        if not confidence.get("uncertainty_method"):
            raise ValueError("confidence needs its 'uncertainty_method' named")
    regions = []
    for n, (f_lo, f_hi), (b_lo, b_hi) in cells:
        # The same rules load_envelope applies: never write a file it would refuse.
        if not all(math.isfinite(x) for x in (f_lo, f_hi, b_lo, b_hi)):
            raise ValueError(f"cell bounds must be finite, got f0 {f_lo}..{f_hi}, B {b_lo}..{b_hi}")
        if not 0 < f_lo <= f_hi:
            raise ValueError(f"cell f0 range must have 0 < low <= high [Hz], got {f_lo}..{f_hi}")
        if not 0 <= b_lo <= b_hi:
            raise ValueError(f"cell B range must have 0 <= low <= high [Ns/m], got {b_lo}..{b_hi}")
        cert = certify_cell(
            k_max, model, n, (f_lo, f_hi), (b_lo, b_hi), grid=grid, tolerance_rel=tolerance_rel
        )
        limit = cert.bound_N_per_m
        region: dict[str, Any] = {
            "name": f"n{n}-f0_{_fmt(f_lo)}-{_fmt(f_hi)}-B_{_fmt(b_lo)}-{_fmt(b_hi)}",
            "n": int(n),
            "f0_Hz": [float(f_lo), float(f_hi)],
            "B_Ns_per_m": [float(b_lo), float(b_hi)],
            "K_N_per_m": [0.0, margin * limit],
            "margin": margin,
            "stability_limit_N_per_m": limit,
            "certification": _certification(cert),
            "predictions": cert.predictions,
        }
        if confident_k_max is not None:
            ccert = certify_cell(
                confident_k_max,
                model,
                n,
                (f_lo, f_hi),
                (b_lo, b_hi),
                grid=grid,
                tolerance_rel=tolerance_rel,
                max_grid=confident_max_grid,
            )
            region["confident_limit_N_per_m"] = ccert.bound_N_per_m
            region["confident_certification"] = _certification(ccert)
            region["K_N_per_m"] = [0.0, margin * min(limit, ccert.bound_N_per_m)]
            for p_nom, p_conf in zip(cert.predictions, ccert.predictions, strict=True):
                p_nom["K_max_confident_N_per_m"] = p_conf["K_max_N_per_m"]
        regions.append(region)
    prov = {
        "tool": "hapticrig.envelope.build_envelope",
        "method": getattr(k_max, "__module__", "") + "." + getattr(k_max, "__name__", "k_max"),
        "created_utc": datetime.now(UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "grid_points_per_axis": grid,
        "certification_tolerance_rel": tolerance_rel,
    }
    prov.update(provenance or {})
    md = _model_dict(model)
    serial = device_serial if device_serial is not None else model_serial(md)
    bound_file = (
        {"model_file": {"path": os.fspath(model_file), "hash": model_file_hash(model_file)}}
        if model_file is not None
        else {}
    )
    basis: dict[str, Any] = (
        {"method": "margin", "margin": margin}
        if confidence is None
        else {"method": "confidence", **confidence, "margin": margin}
    )
    return {
        "schema": SCHEMA,
        "device_model": md,
        "model_hash": model_hash(md),
        **({"device_serial": serial} if serial else {}),
        **bound_file,
        "criterion": criterion,
        "margin": margin,
        "limit_basis": basis,
        "regions": regions,
        "provenance": prov,
    }


def _certification(cert: CellBound) -> dict[str, Any]:
    return {
        "method": cert.method,
        "tolerance_rel": cert.tolerance_rel,
        "sampled_min_N_per_m": cert.sampled_min_N_per_m,
        "grid": cert.grid,
        "evaluations": cert.evaluations,
        **cert.detail,
    }


def save_envelope(envelope: dict[str, Any], path: str | os.PathLike[str]) -> None:
    """Write an envelope as indented JSON (without loader-private keys)."""
    data = {k: v for k, v in envelope.items() if not k.startswith("_")}
    Path(path).write_text(json.dumps(data, indent=2) + "\n")
