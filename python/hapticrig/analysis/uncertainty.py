"""Stiffness limits that hold with a stated probability over a model's uncertainty.

An identified model (``hapticrig identify``) records the joint uncertainty of its
parameters theta = (m [kg], b [Ns/m], c [N][, t_d [s]]) as a mean and a covariance
(the model file's ``"uncertainty"`` block); a hand-written model with ``m_std``,
``b_std``, ``c_std`` gives independent ones. Treating the true device as a draw
from N(theta_hat, Sigma), the *confident* limit at probability P is a K_c with

    Pr_theta[ K_max(theta; B, f0, n) >= K_c ] >= P,

i.e. a lower bound of the (1 - P) quantile of the exact limit. Two methods, both
evaluating the exact boundary (the callable ``k_max``, e.g.
:func:`~hapticrig.analysis.region_limits.region_k_limit`) and nothing linearised
beyond what is stated:

``"ellipsoid"`` (default; worst case over the confidence ellipsoid)
    The P-confidence ellipsoid {(theta - theta_hat)' Sigma^-1 (theta - theta_hat) <=
    r^2}, r^2 = chi2_P(d), holds the true parameters with probability P, so the
    smallest K_max over it is a confident limit (conservative: it bounds the limit
    jointly in all d directions, not only the one K_max is sensitive to). The delay
    is discrete (whole samples), so t_d takes every sample count in
    [t_d - r sigma_td, t_d + r sigma_td] (a box, which contains the ellipsoid's
    shadow). For each, the continuous part is searched along the principal axes of
    its covariance: K_max is evaluated at both ends theta_hat +- r sqrt(lambda_j) v_j
    of every axis (the exact boundary's sensitivity as a secant over the whole
    radius, so a branch of the limit that only binds away from the nominal point --
    e.g. the quantization condition as c drops -- is seen), the one-sided drops
    D_j = K_0 - min(K(+), K(-)) are combined as K_0 - ||D|| (the exact worst case
    of a limit linear in each half-axis) and K_max is also evaluated at the
    combined worst point on the ellipsoid; the smaller of the two is kept. About
    2 d + 2 evaluations per delay: cheap enough to certify envelope cells with.

``"sampling"`` (distribution-free check of the above; Wilks' order statistic)
    N draws of theta (t_d rounded to whole samples, m kept > 0, b, c, t_d >= 0), the
    exact K_max of each, and the k-th smallest, with k the largest order such that
    Pr[Binomial(N, 1 - P) >= k] >= ``statistic_confidence`` (0.95): then the k-th
    smallest is below the true (1 - P) quantile with that confidence, whatever the
    shape of K_max(theta). N defaults to the fewest draws for k = 1 (299 at P = 0.99).

The tests compare both with a brute-force quantile of many draws.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np
from scipy import stats

__all__ = [
    "METHODS",
    "ConfidentLimit",
    "ParameterUncertainty",
    "check_confidence",
    "uncertainty_warning",
    "confident_k_max",
    "parameter_uncertainty",
    "perturbed_model",
    "sample_k_max",
    "wilks_draws",
    "wilks_order",
]

METHODS = ("ellipsoid", "sampling")
_PARAMS = ("m_kg", "b_Ns_per_m", "c_N", "td_s")
_STD_KEYS = {"m_kg": "m_std_kg", "b_Ns_per_m": "b_std_Ns_per_m", "c_N": "c_std_N"}


class ParameterUncertainty(NamedTuple):
    """Mean and covariance of the uncertain parameters (SI units).

    Attributes
    ----------
    parameters : tuple of str
        Names among ``m_kg``, ``b_Ns_per_m``, ``c_N``, ``td_s``.
    mean : numpy.ndarray
        The model's values [kg, Ns/m, N, s].
    covariance : numpy.ndarray
        Their covariance (squared units).
    source : str
        ``"model uncertainty"`` (identified) or ``"independent m_std, b_std, c_std"``.
    """

    parameters: tuple[str, ...]
    mean: np.ndarray
    covariance: np.ndarray
    source: str


class ConfidentLimit(NamedTuple):
    """A stiffness limit at probability P over the model's uncertainty.

    Attributes
    ----------
    K_confident : float
        The limit that holds with probability ``confidence`` [N/m].
    K_nominal : float
        The nominal model's limit at the same B, f0, n [N/m].
    confidence : float
        P.
    method : str
        ``"ellipsoid"`` or ``"sampling"``.
    evaluations : int
        Exact-limit evaluations spent.
    detail : dict
        Method details (radius, draws, order statistic, worst-case point).
    """

    K_confident: float
    K_nominal: float
    confidence: float
    method: str
    evaluations: int
    detail: dict[str, Any]


def check_confidence(confidence: float, option: str = "confidence") -> float:
    """``confidence`` as a float in the open interval (0, 1), else a ValueError naming it."""
    p = float(confidence)
    if not (math.isfinite(p) and 0.0 < p < 1.0):
        raise ValueError(
            f"--{option} must be a probability in the open interval (0, 1), got {confidence!r}; "
            f"e.g. --{option} 0.99"
        )
    return p


def uncertainty_warning(model: Any) -> str | None:
    """A sentence when the model's uncertainty is likely optimistic, else None.

    An identified model's per-fit covariance without the segment bootstrap assumes
    white residuals; short noisy records then understate the error (seen on the
    simulator: 2 trials of 3 s with 0.02 N force noise, c off by 5 sigma).
    """
    d = _as_dict(model)
    block = d.get("uncertainty")
    if isinstance(block, dict) and block.get("bootstrap_resamples", 1) == 0:
        return (
            "the model's uncertainty was identified without the segment bootstrap, which "
            "short or noisy records make optimistic; identify with --bootstrap 30"
        )
    return None


def _as_dict(model: Any) -> dict[str, Any]:
    return model if isinstance(model, dict) else model.to_dict()


def parameter_uncertainty(model: Any) -> ParameterUncertainty:
    """The uncertainty a model carries: its ``uncertainty`` block, else its ``*_std``.

    Raises
    ------
    ValueError
        If the model records no uncertainty at all (a hand-written model without
        ``m_std_kg`` etc.): the message says how to get one.
    """
    d = _as_dict(model)
    block = d.get("uncertainty")
    if isinstance(block, dict) and block.get("parameters"):
        names = tuple(block["parameters"])
        cov = np.asarray(block["covariance"], dtype=float).reshape(len(names), len(names))
        mean = np.array([float(d[k]) for k in names])
        return ParameterUncertainty(names, mean, 0.5 * (cov + cov.T), "model uncertainty")
    names_l, sig = [], []
    for k, sk in _STD_KEYS.items():
        s = d.get(sk)
        if s is not None and math.isfinite(float(s)):
            names_l.append(k)
            sig.append(float(s))
    if not names_l:
        raise ValueError(
            f"device model '{d.get('name', '')}' records no uncertainty (no 'uncertainty' "
            "block, no m_std_kg / b_std_Ns_per_m / c_std_N): identify it with `hapticrig "
            "identify`, or add the standard deviations to the model file, or use --margin"
        )
    names = tuple(names_l)
    mean = np.array([float(d[k]) for k in names])
    return ParameterUncertainty(
        names, mean, np.diag(np.square(sig)), "independent m_std, b_std, c_std"
    )


def perturbed_model(model: Any, values: dict[str, float]) -> Any:
    """A copy of ``model`` with some parameters replaced, kept physical.

    m is kept >= 1e-6 of its nominal value, b, c >= 0, and t_d is rounded to a
    whole number of samples >= 0 (the discrete analysis needs it so).
    """
    d = dict(_as_dict(model))
    d.pop("uncertainty", None)
    for k, x in values.items():
        if k == "m_kg":
            x = max(float(x), 1e-6 * float(d["m_kg"]))
        elif k == "td_s":
            T = float(d["T_s"])
            x = max(0.0, round(float(x) / T)) * T
        else:
            x = max(float(x), 0.0)
        d[k] = x
    cls = type(model) if not isinstance(model, dict) else None
    if cls is None:
        return d
    return cls.from_dict(d, "perturbed model")


def wilks_order(draws: int, confidence: float, statistic_confidence: float = 0.95) -> int:
    """Largest k with Pr[Binomial(draws, 1 - P) >= k] >= statistic_confidence (0: none)."""
    q = 1.0 - confidence
    # Pr[X >= k] = sf(k - 1); decreasing in k
    k = 0
    while k < draws and stats.binom.sf(k, draws, q) >= statistic_confidence:
        k += 1
    return k


def wilks_draws(confidence: float, statistic_confidence: float = 0.95) -> int:
    """Fewest draws whose minimum bounds the (1 - P) quantile with that confidence."""
    return int(math.ceil(math.log(1.0 - statistic_confidence) / math.log(confidence)))


def _draws(unc: ParameterUncertainty, count: int, seed: int) -> np.ndarray:
    w, v = np.linalg.eigh(unc.covariance)
    root = v * np.sqrt(np.clip(w, 0.0, None))
    rng = np.random.default_rng(seed)
    return unc.mean + rng.standard_normal((count, len(unc.parameters))) @ root.T


def sample_k_max(
    k_max: Callable[[Any, float, float, int], float],
    model: Any,
    B: float,
    f0: float,
    n: int,
    *,
    draws: int,
    seed: int = 0,
) -> np.ndarray:
    """The exact limit [N/m] of ``draws`` devices drawn from the model's uncertainty."""
    unc = parameter_uncertainty(model)
    out = np.empty(draws)
    for i, theta in enumerate(_draws(unc, draws, seed)):
        m = perturbed_model(model, dict(zip(unc.parameters, theta, strict=True)))
        out[i] = float(k_max(m, B, f0, n))
    return out


def confident_k_max(
    k_max: Callable[[Any, float, float, int], float],
    model: Any,
    B: float,
    f0: float,
    n: int,
    *,
    confidence: float = 0.99,
    method: str = "ellipsoid",
    draws: int | None = None,
    statistic_confidence: float = 0.95,
    seed: int = 0,
) -> ConfidentLimit:
    """The limit K [N/m] at (B [Ns/m], f0 [Hz], n) that holds with probability P.

    Parameters
    ----------
    k_max : callable
        ``k_max(model, B, f0, n) -> K [N/m]``, the exact limit (e.g. a region's).
    model : DeviceModel
        The device with its uncertainty (:func:`parameter_uncertainty`).
    B, f0, n : float, float, int
        Virtual damping [Ns/m], filter cut-off [Hz], filter order.
    confidence : float
        P in (0, 1).
    method : {"ellipsoid", "sampling"}
        See the module docstring.
    draws : int, optional
        Draws of the sampling method (default :func:`wilks_draws`).
    statistic_confidence : float
        Confidence of the sampling method's order statistic.
    seed : int
        Seed of the draws.

    Returns
    -------
    ConfidentLimit

    Raises
    ------
    ValueError
        P outside (0, 1), an unknown method, too few draws for P, or a model
        without uncertainty.
    """
    p = check_confidence(confidence)
    if method not in METHODS:
        raise ValueError(f"uncertainty method must be one of {METHODS}, got {method!r}")
    unc = parameter_uncertainty(model)
    k0 = float(k_max(model, B, f0, n))
    if method == "sampling":
        count = wilks_draws(p, statistic_confidence) if draws is None else int(draws)
        order = wilks_order(count, p, statistic_confidence)
        if order < 1:
            raise ValueError(
                f"{count} draws are too few for a limit at confidence {p:g} (need at least "
                f"{wilks_draws(p, statistic_confidence)}); raise --draws"
            )
        values = np.sort(sample_k_max(k_max, model, B, f0, n, draws=count, seed=seed))
        return ConfidentLimit(
            float(values[order - 1]),
            k0,
            p,
            method,
            count + 1,
            {
                "draws": count,
                "order_statistic": order,
                "statistic_confidence": statistic_confidence,
                "seed": seed,
            },
        )
    return _ellipsoid(k_max, model, B, f0, n, unc, p, k0)


def _ellipsoid(
    k_max: Callable[[Any, float, float, int], float],
    model: Any,
    B: float,
    f0: float,
    n: int,
    unc: ParameterUncertainty,
    p: float,
    k0: float,
) -> ConfidentLimit:
    names = list(unc.parameters)
    d = len(names)
    r = math.sqrt(float(stats.chi2.ppf(p, d)))
    evaluations = 1
    cont = [i for i, k in enumerate(names) if k != "td_s"]
    cov_c = unc.covariance[np.ix_(cont, cont)]
    mean_c = unc.mean[cont]
    base = _as_dict(model)
    T = float(base["T_s"])
    td0 = float(base["td_s"])
    if "td_s" in names:
        j = names.index("td_s")
        s_td = math.sqrt(max(unc.covariance[j, j], 0.0))
        lo = max(0, math.floor((td0 - r * s_td) / T + 1e-9))
        hi = max(lo, math.ceil((td0 + r * s_td) / T - 1e-9))
        delays = [i * T for i in range(lo, hi + 1)]
    else:
        delays = [td0]
    worst = math.inf
    worst_detail: dict[str, Any] = {}
    cont_names = [names[i] for i in cont]
    for td in delays:
        extra = {"td_s": td} if "td_s" in names else {}

        def at(x: np.ndarray, extra: dict[str, float] = extra) -> float:
            values = dict(zip(cont_names, x, strict=True))
            return float(k_max(perturbed_model(model, {**values, **extra}), B, f0, n))

        kc = at(mean_c) if extra else k0
        evaluations += 1 if extra else 0
        # one-sided drops along the principal axes, at the ellipsoid's surface
        lam, vec = np.linalg.eigh(cov_c)
        axes = [(vec[:, q] * math.sqrt(lv), q) for q, lv in enumerate(lam) if lv > 0]
        drops = np.zeros(len(axes))
        signs = np.zeros(len(axes))
        for a, (u, _) in enumerate(axes):
            k_plus, k_minus = at(mean_c + r * u), at(mean_c - r * u)
            evaluations += 2
            drops[a] = max(0.0, kc - min(k_plus, k_minus))
            signs[a] = 1.0 if k_plus < k_minus else -1.0
        total = float(np.linalg.norm(drops))
        k_lin = kc - total
        if total > 0:
            x_star = mean_c + sum(
                signs[a] * r * axes[a][0] * drops[a] / total for a in range(len(axes))
            )
            k_eval = at(x_star)
            evaluations += 1
        else:
            x_star, k_eval = mean_c, kc
        k_td = max(0.0, min(k_lin, k_eval))
        if k_td < worst:
            worst = k_td
            worst_detail = {
                "worst_point": {
                    **{k: float(x) for k, x in zip(cont_names, x_star, strict=True)},
                    **extra,
                },
                "first_order_N_per_m": float(k_lin),
                "at_worst_point_N_per_m": float(k_eval),
            }
    return ConfidentLimit(
        float(worst),
        k0,
        p,
        "ellipsoid",
        evaluations,
        {
            "radius_sigma": r,
            "dimensions": d,
            "parameters": names,
            "delays_s": delays,
            "uncertainty_source": unc.source,
            **worst_detail,
        },
    )
