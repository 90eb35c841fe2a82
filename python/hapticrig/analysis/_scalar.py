"""Bounded scalar minimization without scipy (private; keeps ``import`` of the
one-configuration path light).

Golden-section search with safeguarded parabolic steps: each step fits a parabola
through the best three points and takes its vertex when it falls inside the
bracket and shrinks it enough, otherwise a golden-section step. Stops when the
bracket is narrower than ``2 (xatol + sqrt(eps) |x|)``.
"""

from __future__ import annotations

import math
from collections.abc import Callable

__all__: list[str] = []

_GOLD = 0.5 * (3.0 - math.sqrt(5.0))
_SQRT_EPS = math.sqrt(2.220446049250313e-16)


def bounded_min(
    f: Callable[[float], float], lo: float, hi: float, xatol: float, max_iter: int = 200
) -> tuple[float, float]:
    """(x, f(x)) minimizing ``f`` on [lo, hi] to within ``xatol`` (unimodal f)."""
    a, b = float(lo), float(hi)
    x = w = v = a + _GOLD * (b - a)
    fx = fw = fv = f(x)
    d = e = 0.0
    for _ in range(max_iter):
        m = 0.5 * (a + b)
        tol = _SQRT_EPS * abs(x) + xatol / 3.0
        if abs(x - m) <= 2.0 * tol - 0.5 * (b - a):
            break
        parabolic = False
        if abs(e) > tol:
            r = (x - w) * (fx - fv)
            q = (x - v) * (fx - fw)
            p = (x - v) * q - (x - w) * r
            q = 2.0 * (q - r)
            if q > 0.0:
                p = -p
            q = abs(q)
            if abs(p) < abs(0.5 * q * e) and q * (a - x) < p < q * (b - x):
                e, d = d, p / q
                u = x + d
                if u - a < 2.0 * tol or b - u < 2.0 * tol:
                    d = tol if x < m else -tol
                parabolic = True
        if not parabolic:
            e = (b - x) if x < m else (a - x)
            d = _GOLD * e
        u = x + (d if abs(d) >= tol else (tol if d > 0 else -tol))
        fu = f(u)
        if fu <= fx:
            if u < x:
                b = x
            else:
                a = x
            v, fv, w, fw, x, fx = w, fw, x, fx, u, fu
        else:
            if u < x:
                a = u
            else:
                b = u
            if fu <= fw or w == x:
                v, fv, w, fw = w, fw, u, fu
            elif fu <= fv or v == x or v == w:
                v, fv = u, fu
    return x, fx
