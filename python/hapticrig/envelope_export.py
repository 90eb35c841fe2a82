"""The safe-gains envelope of one region, with its recommended (stiffest) gains.

``hapticrig export-gains`` and the demo write what :func:`export_region_envelope`
returns with :func:`hapticrig.envelope.save_envelope`.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from typing import Any

from ._core import DeviceModel
from .analysis.region_limits import region_k_limit
from .analysis.regions import parse_region
from .analysis.search import stiffest
from .analysis.uncertainty import check_confidence, confident_k_max, parameter_uncertainty
from .envelope import build_envelope, check_gains

__all__ = ["export_region_envelope"]


def export_region_envelope(
    model: DeviceModel,
    region: str = "B1",
    *,
    margin: float = 0.8,
    orders: Sequence[int] = (1, 2, 3),
    f0_edges_Hz: Sequence[float] = (20.0, 30.0, 50.0, 100.0, 200.0),
    B_edges_Ns_per_m: Sequence[float] = (0.0, 0.5, 1.0, 2.0, 5.0),
    grid: int = 3,
    provenance: dict[str, Any] | None = None,
    device_serial: str | None = None,
    model_file: str | os.PathLike[str] | None = None,
    confidence: float | None = None,
    uncertainty_method: str = "ellipsoid",
    tolerance_rel: float = 0.02,
) -> dict[str, Any]:
    """The safe-gains envelope of ``region`` for ``model`` with its recommended gains.

    Cells are every (n, f0 bin, B bin) of the edges, plus a small cell (±2 % in B
    and f0) around the stiffest gains of the region (Table I grid search). The
    recommended point is the optimum's B, f0, n with the largest K the envelope
    allows there (``margin`` times the certified limit over that small cell, a little
    below ``margin`` times the stiffest K). Each cell's limit is a bound of
    :func:`~hapticrig.analysis.region_limits.region_k_limit` over the whole cell,
    certified by :func:`hapticrig.envelope.certify_cell` from a ``grid`` x ``grid``
    grid (monotone, or refined to ``tolerance_rel``).

    With ``confidence`` P the envelope's basis is the limit that holds with
    probability P over the model's uncertainty
    (:func:`hapticrig.analysis.uncertainty.confident_k_max`, ``uncertainty_method``),
    certified over each cell the same way, and ``margin`` applies to it (1 by
    default from the command line: the probability is the safety factor); the
    recommended gains carry ``"probability": P``.

    Parameters
    ----------
    model : DeviceModel
        The identified device (with the delay the loop will run with).
    region : str
        "A1".."A4" or "B1".."B4".
    margin : float
        Fraction of each predicted limit the envelope allows, in (0, 1].
    orders : sequence of int
        Filter orders of the cells.
    f0_edges_Hz : sequence of float
        Bin edges of the filter cut-off [Hz].
    B_edges_Ns_per_m : sequence of float
        Bin edges of the virtual damping [Ns/m].
    grid : int
        Points per axis of the first grid of each cell's certification.
    provenance : dict, optional
        Extra provenance recorded in the file (model file, tool, device).
    device_serial : str, optional
        The one device the envelope applies to; default the serial of the device the
        model was identified on (none for a hand-written model).
    model_file : path-like, optional
        The identified model's file, recorded with the hash of its bytes
        (`hapticrig run --gains`, through :func:`hapticrig.envelope.check_device`, refuses
        another or a re-identified file).
    confidence : float, optional
        P in (0, 1): build on the confident limits instead of the nominal ones.
    uncertainty_method : {"ellipsoid", "sampling"}
        Method of the confident limits.
    tolerance_rel : float
        Target tolerance of refined cell bounds.

    Returns
    -------
    dict
        The envelope, with an extra ``"recommended"`` member
        ``{region, K_N_per_m, B_Ns_per_m, f0_Hz, n, stiffest_K_N_per_m, binding}``.

    Raises
    ------
    ValueError
        A margin outside (0, 1], a confidence outside (0, 1), an unknown or C region,
        a region empty for the model, or a confidence for a model without uncertainty.
    """
    if not 0 < margin <= 1:
        raise ValueError(f"--margin must be in (0, 1], got {margin}; e.g. 0.8")
    if confidence is not None:
        check_confidence(confidence)
        parameter_uncertainty(model)  # fails early, naming the fix, without uncertainty
    if parse_region(region)[0] == "C":
        raise ValueError(f"region {region!r} is uncoupled-unstable; export A1..A4 or B1..B4")
    best = stiffest(model, regions=(region,), orders=orders, grid="paper").regions[region]
    if not (math.isfinite(best.K_max) and best.K_max > 0):
        raise ValueError(
            f"region {region} is empty for this model on the Table I grid (K_max = "
            f"{best.K_max}); try another region, e.g. B2"
        )
    cells = [
        (int(n), (float(a), float(b)), (float(c), float(d)))
        for n in orders
        for a, b in zip(f0_edges_Hz, f0_edges_Hz[1:], strict=False)
        for c, d in zip(B_edges_Ns_per_m, B_edges_Ns_per_m[1:], strict=False)
    ]
    n_best = int(best.n or 0)
    f_best = float(best.f0 or 0.0)
    if n_best > 0 and f_best > 0:
        cells.append(
            (n_best, (0.98 * f_best, 1.02 * f_best), (0.98 * best.B, 1.02 * best.B + 1e-9))
        )

    # neighbouring cells share their edges' grid points: evaluate each point once
    nominal: dict[tuple[float, float, int], float] = {}
    shared: dict[tuple[float, float, int], float] = {}

    def k_limit(m: Any, B: float, f0: float, n: int) -> float:
        if m is not model:  # a device drawn from the uncertainty
            return region_k_limit(m, B, f0, n, region)
        key = (float(B), float(f0), int(n))
        if key not in nominal:
            nominal[key] = region_k_limit(m, B, f0, n, region)
        return nominal[key]

    k_limit.__name__ = f"region_k_limit[{region}]"
    prov = {"region": region, "tool": "hapticrig export-gains", **(provenance or {})}
    conf_kw: dict[str, Any] = {}
    if confidence is not None:
        p = float(confidence)

        def k_confident(m: Any, B: float, f0: float, n: int) -> float:
            key = (float(B), float(f0), int(n))
            if m is not model or key not in shared:
                value = confident_k_max(
                    k_limit, m, B, f0, n, confidence=p, method=uncertainty_method
                ).K_confident
                if m is not model:
                    return value
                shared[key] = value
            return shared[key]

        unc = parameter_uncertainty(model)
        conf_kw = {
            "confident_k_max": k_confident,
            "confidence": {
                "confidence": p,
                "uncertainty_method": uncertainty_method,
                "uncertainty_doc": "hapticrig.analysis.uncertainty",
                "uncertain_parameters": list(unc.parameters),
                "uncertainty_source": unc.source,
            },
        }
    env = build_envelope(
        model,
        cells,
        k_max=k_limit,
        margin=margin,
        grid=grid,
        provenance=prov,
        criterion=f"region {region}: uncoupled stability (21) and quantization condition",
        device_serial=device_serial,
        model_file=model_file,
        tolerance_rel=tolerance_rel,
        **conf_kw,
    )
    # the largest K the envelope allows at the optimum's B, f0, n (its own small cell)
    allowed = check_gains(
        env,
        0.0,
        float(best.B),
        f_best if n_best else 0.0,
        n_best,
        device_serial=env.get("device_serial"),
    )
    env["recommended"] = {
        "region": region,
        "K_N_per_m": float(allowed.limit_K_N_per_m or 0.0),
        "B_Ns_per_m": float(best.B),
        "f0_Hz": f_best if n_best else 0.0,
        "n": n_best,
        "stiffest_K_N_per_m": float(best.K_max),
        "binding": best.binding,
        "basis": env["limit_basis"]["method"],
        **({"probability": float(confidence)} if confidence is not None else {}),
    }
    return env
