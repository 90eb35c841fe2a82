"""High-precision (mpmath) reference for the uncoupled stability boundary.

Independent of the package's double-precision path: G(z) comes from the
partial-fraction ZOH formula G(z) = (1/b)[T/(z-1) - tau (1-p)/(z-p)], tau = m/b,
p = exp(-bT/m), not from a matrix exponential; the crossing is solved on
F(theta) = -(z^k / G + B D H^n) and checked with polynomial roots in z.
"""

from __future__ import annotations

import mpmath as mp

__all__ = ["MpLoop"]


class MpLoop:
    """The uncoupled loop of a device with the spring-damper law, in mpmath."""

    def __init__(self, m, b, T, k, B, f0, n, dps: int = 50) -> None:
        mp.mp.dps = dps
        self.m, self.b, self.T = mp.mpf(m), mp.mpf(b), mp.mpf(T)
        self.k, self.B, self.n = int(k), mp.mpf(B), int(n)
        self.a = mp.exp(-2 * mp.pi * mp.mpf(f0) * self.T) if n else mp.mpf(0)
        self.p = mp.exp(-self.b * self.T / self.m)
        self.tau = self.m / self.b

    def G(self, z):
        return (self.T / (z - 1) - self.tau * (1 - self.p) / (z - self.p)) / self.b

    def damper(self, z):
        d = self.B * (z - 1) / (self.T * z)
        if self.n:
            d *= ((1 - self.a) * z / (z - self.a)) ** self.n
        return d

    def F(self, theta):
        z = mp.expj(theta)
        return -(z**self.k / self.G(z) + self.damper(z))

    def crossing(self, theta0):
        """(K, theta) of the crossing nearest theta0 [rad]."""
        th = mp.findroot(lambda t: mp.im(self.F(t)), mp.mpf(theta0), tol=mp.mpf(10) ** (-40))
        return mp.re(self.F(th)), th

    def char_poly(self, K):
        """Characteristic polynomial in z (descending coefficients)."""
        one = [mp.mpf(1)]

        def mul(a, b):
            out = [mp.mpf(0)] * (len(a) + len(b) - 1)
            for i, x in enumerate(a):
                for j, y in enumerate(b):
                    out[i + j] += x * y
            return out

        def add(a, b):
            n = max(len(a), len(b))
            a = [mp.mpf(0)] * (n - len(a)) + a
            b = [mp.mpf(0)] * (n - len(b)) + b
            return [x + y for x, y in zip(a, b, strict=True)]

        def power(a, e):
            out = one
            for _ in range(e):
                out = mul(out, a)
            return out

        T, p, tau, b, a, n, k = self.T, self.p, self.tau, self.b, self.a, self.n, self.k
        DG = mul([1, -1], [1, -p])
        NG = [(T - tau * (1 - p)) / b, (-T * p + tau * (1 - p)) / b]
        if n:
            za = power([1, -a], n)
            lhs = mul(mul(DG, za), power([1, 0], k))
            rhs = add(
                [K * c for c in za],
                [self.B / T * (1 - a) ** n * c for c in mul([1, -1], power([1, 0], n - 1))],
            )
        else:
            lhs = mul(DG, power([1, 0], k + 1))
            rhs = add([K, 0], [self.B / T, -self.B / T])
        return add(lhs, mul(NG, rhs))

    def spectral_radius(self, K):
        roots = mp.polyroots(self.char_poly(mp.mpf(K))[::-1], maxsteps=800, extraprec=800, asc=True)
        return max(abs(r) for r in roots)
