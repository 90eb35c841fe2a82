"""Classification into the stability regions A/B/C (Fig. 4) and quantization-error
regions 1/2/3/4 (Fig. 5), and the K-sets of the twelve intersection regions.

Stability regions: A = sampled-data passive (13) and uncoupled stable; B =
uncoupled stable (21) but not passive; C = uncoupled unstable.
Quantization regions: 1 = quantization-error passive (44); 2 = not 1 but no
malicious-touch limit cycles (52); 3 = malicious-touch limit cycles possible but
no uncoupled ones (53); 4 = uncoupled limit cycles expected.

For fixed (B, f0, n) every condition is an interval of K: passivity and (44),
(52), (53) because their right sides are affine or piecewise linear in K, and
uncoupled stability on the connected set (0, K_max) reached from small K. So each
intersection region is a finite union of K-intervals, computed exactly here.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

from . import _validate as v
from .passivity import DEFAULT_N_THETA, passivity_k_interval, sampled_data_passive
from .plant import condition_notes
from .quantization import BAF_CONVENTIONS, baf_attenuation, baf_factor
from .stability import uncoupled_k_max, uncoupled_stability
from .transfer_function import spring_damper_q

__all__ = [
    "REGION_NAMES",
    "Classification",
    "RegionSets",
    "classify",
    "parse_region",
    "region_sets",
]

Intervals = list[tuple[float, float]]

REGION_NAMES = tuple(f"{s}{q}" for s in "ABC" for q in "1234")


class Classification(NamedTuple):
    """Where one configuration (K, B, f0, n) lies for a device.

    Attributes
    ----------
    sampled_data_passive, uncoupled_stable, quantization_error_passive,
    no_malicious_limit_cycles, no_uncoupled_limit_cycles : bool
        Inequalities (13), (21), (44), (52), (53).
    stability_region : str
        "A", "B" or "C".
    quantization_region : int
        1, 2, 3 or 4.
    gain_margin : float
        Of L(z) (Eq. 22); inf when unbounded.
    l1_norm : float
        ||Q||_l1 [N/m].
    baf_sum : float
        |Q|_BAF = Q(-1) [N/m], signed as in Eq. (51).
    w_star : float
        Phase-crossover frequency [rad/s].
    k_max_uncoupled : float
        Uncoupled stability boundary at this (B, f0, n) [N/m].
    passivity_required_damping : float
        sup of the right side of (13) [Ns/m].
    baf_convention : str
        Convention used for (52), (53) (see :mod:`hapticrig.analysis.quantization`).
    plant_notes : tuple of str
        How each condition treats the model's plant elements ("condition: note",
        e.g. "passivity (13): rigid model only: ..."); empty for a rigid model
        (:func:`hapticrig.analysis.plant.condition_notes`).
    """

    sampled_data_passive: bool
    uncoupled_stable: bool
    quantization_error_passive: bool
    no_malicious_limit_cycles: bool
    no_uncoupled_limit_cycles: bool
    stability_region: str
    quantization_region: int
    gain_margin: float
    l1_norm: float
    baf_sum: float
    w_star: float
    k_max_uncoupled: float
    passivity_required_damping: float
    baf_convention: str
    plant_notes: tuple[str, ...] = ()

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict (non-finite numbers become None)."""
        out: dict[str, Any] = {}
        for key, val in self._asdict().items():
            if isinstance(val, float) and not math.isfinite(val):
                val = None
            out[key] = list(val) if isinstance(val, tuple) else val
        return out


def classify(
    model,
    K: float,
    B: float,
    f0: float | None,
    n: int,
    *,
    baf_convention: str = "abs",
    n_theta: int = DEFAULT_N_THETA,
) -> Classification:
    """Classify one configuration (K [N/m], B [Ns/m], f0 [Hz], n) for a device model.

    This is the per-configuration reference path; :func:`hapticrig.analysis.classify`
    also takes arrays (:func:`hapticrig.analysis.batch.classify_many`).

    Parameters
    ----------
    model : hapticrig.DeviceModel
    K, B : float
        Virtual stiffness [N/m] and damping [Ns/m].
    f0 : float or None
        Cut-off [Hz]; None or n = 0 means no filter.
    n : int
        Filter order (0 = none).
    baf_convention : {"abs", "table1", "printed"}
        Reading of Inequalities (52)/(53); see :mod:`hapticrig.analysis.quantization`.
    n_theta : int
        Frequency grid of the passivity supremum (refined around maxima).

    Returns
    -------
    Classification
    """
    _m, b, c, delta, T, k = v.model_params(model)
    q = spring_damper_q(K, B, f0, n, k, T)
    frac, use_abs = baf_factor(baf_convention)
    st = uncoupled_stability(model, q.K, q.B, q.f0, q.n)
    pas = sampled_data_passive(model, q, n_theta)
    l1 = q.l1_norm()
    baf = q.baf_sum()
    bafv = (abs(baf) if use_abs else baf) * baf_attenuation(model)
    qp = bool(c > l1 * delta)
    nm = bool(c > bafv * frac * delta)
    nu = bool(c + b * delta / T > bafv * frac * delta)
    srg = "A" if (pas.passive and st.stable) else ("B" if st.stable else "C")
    qrg = 1 if qp else 2 if nm else 3 if nu else 4
    return Classification(
        pas.passive,
        st.stable,
        qp,
        nm,
        nu,
        srg,
        qrg,
        st.gain_margin,
        l1,
        baf,
        st.w_star,
        st.k_max,
        pas.required_damping,
        baf_convention,
        tuple(f"{cond}: {note}" for cond, note in condition_notes(model).items()),
    )


# -- interval sets ---------------------------------------------------------------------
def _iv(lo: float, hi: float) -> Intervals:
    lo = max(lo, 0.0)
    return [(lo, hi)] if hi > lo else []


def _intersect(a: Intervals, b: Intervals) -> Intervals:
    out = []
    for lo1, hi1 in a:
        for lo2, hi2 in b:
            lo, hi = max(lo1, lo2), min(hi1, hi2)
            if hi > lo:
                out.append((lo, hi))
    return sorted(out)


def _subtract(a: Intervals, b: Intervals) -> Intervals:
    out = a
    for lo2, hi2 in b:
        nxt = []
        for lo1, hi1 in out:
            if hi2 <= lo1 or lo2 >= hi1:
                nxt.append((lo1, hi1))
                continue
            if lo2 > lo1:
                nxt.append((lo1, lo2))
            if hi2 < hi1:
                nxt.append((hi2, hi1))
        out = nxt
    return out


def sup(intervals: Intervals) -> float:
    """Supremum of a union of intervals (0 when empty)."""
    return max((hi for _lo, hi in intervals), default=0.0)


def parse_region(name: str) -> tuple[str, int, str]:
    """("B", 2, convention) from "B2" (Table I) or "B2-eq52" (Eq. 52 with |Q(-1)| Delta/2)."""
    base, _, suffix = name.strip().upper().partition("-")
    if base not in REGION_NAMES or suffix not in ("", "EQ52"):
        raise ValueError(
            f"unknown region {name!r}; use one of {', '.join(REGION_NAMES)}, optionally "
            "with the suffix -eq52 (Eq. 52 read as c > |Q(-1)| Delta/2 instead of Table I's "
            "c > |Q(-1)| Delta)"
        )
    return base[0], int(base[1]), ("abs" if suffix else "table1")


class RegionSets(NamedTuple):
    """The K-intervals [N/m] of each condition at one (B, f0, n)."""

    stable: Intervals
    passive: Intervals
    q1: Intervals
    q_malicious_free: Intervals
    q_uncoupled_free: Intervals

    def region(self, stab: str, quant: int) -> Intervals:
        everything = _iv(0.0, math.inf)
        srg = {
            "A": _intersect(self.passive, self.stable),
            "B": _subtract(self.stable, self.passive),
            "C": _subtract(everything, self.stable),
        }[stab]
        qrg = {
            1: self.q1,
            2: _subtract(self.q_malicious_free, self.q1),
            3: _subtract(self.q_uncoupled_free, self.q_malicious_free),
            4: _subtract(everything, self.q_uncoupled_free),
        }[quant]
        return _intersect(srg, qrg)


def quantization_sets(
    model, B: float, f0: float | None, n: int, convention: str
) -> tuple[Intervals, Intervals, Intervals]:
    """K-intervals of (44), (52) and (53) at (B, f0, n)."""
    _m, b, c, delta, T, k = v.model_params(model)
    q = spring_damper_q(0.0, B, f0, n, k, T)
    if delta == 0.0:
        return _iv(0, math.inf), _iv(0, math.inf), _iv(0, math.inf)
    g0, s1 = q.damper_l1_parts()
    cb = c / delta
    q1 = _iv(-cb + abs(q.B) * s1 - q.B * g0, cb - abs(q.B) * s1 - q.B * g0)
    frac, use_abs = baf_factor(convention)
    d = q.B * q.damper_baf()
    att = baf_attenuation(model)

    def baf_set(budget: float) -> Intervals:
        bound = budget / (frac * delta * att)
        if use_abs:
            return _iv(-bound - d, bound - d)
        return _iv(-bound - d, math.inf) if k % 2 else _iv(-math.inf, bound - d)

    return q1, baf_set(c), baf_set(c + b * delta / T)


def region_sets(
    model,
    B: float,
    f0: float | None,
    n: int,
    *,
    convention: str = "table1",
    k_stab: float | None = None,
    need_passive: bool = True,
    n_theta: int = DEFAULT_N_THETA,
) -> RegionSets:
    """All condition K-sets at (B, f0, n); ``k_stab`` reuses a known uncoupled K_max."""
    if convention not in BAF_CONVENTIONS:
        raise ValueError(f"unknown convention {convention!r}; use one of {BAF_CONVENTIONS}")
    ks = uncoupled_k_max(model, B, f0, n) if k_stab is None else k_stab
    stable = _iv(0.0, ks)
    passive: Intervals = []
    if need_passive:
        lo, hi = passivity_k_interval(model, B, f0, n, n_theta)
        if math.isfinite(hi):
            passive = _iv(lo, hi)
    q1, qm, qu = quantization_sets(model, B, f0, n, convention)
    return RegionSets(stable, passive, q1, qm, qu)
