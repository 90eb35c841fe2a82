"""High-precision (mpmath) reference for the uncoupled stability boundary.

Independent of the package's double-precision path: G(z) comes from the
partial-fraction ZOH formula G(z) = (1/b)[T/(z-1) - tau (1-p)/(z-p)], tau = m/b,
p = exp(-bT/m), not from a matrix exponential; the crossing is solved on
F(theta) = -(z^k / G + B D H^n) and checked with polynomial roots in z.

MpElementsLoop does the same for a plant with a structural mode and an
amplifier lag: G(z) = C (zI - Phi)^-1 Gamma_B with Phi = e^{AT} and Gamma_B
from a 40-digit matrix exponential of the motor/handle state (x1, v1, x2, v2,
F_a) written out here independently (absolute positions, not the package's
deflection state), and den/num of G by Faddeev-LeVerrier in mpmath.
"""

from __future__ import annotations

import mpmath as mp

__all__ = ["MpElementsLoop", "MpLoop"]


class MpLoop:
    """The uncoupled loop of a device with the spring-damper law, in mpmath."""

    def __init__(self, m, b, T, k, B, f0, n, dps: int = 50) -> None:
        mp.mp.dps = dps
        self.m, self.b, self.T = mp.mpf(m), mp.mpf(b), mp.mpf(T)
        self.k, self.B, self.n = int(k), mp.mpf(B), int(n)
        self.a = mp.exp(-2 * mp.pi * mp.mpf(f0) * self.T) if n else mp.mpf(0)
        self.p = mp.exp(-self.b * self.T / self.m)
        self.tau = self.m / self.b
        T, p, tau, b = self.T, self.p, self.tau, self.b
        self.DG = _mul([1, -1], [1, -p])
        self.NG = [(T - tau * (1 - p)) / b, (-T * p + tau * (1 - p)) / b]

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
        T, a, n, k = self.T, self.a, self.n, self.k
        DG, NG = self.DG, self.NG
        if n:
            za = _power([1, -a], n)
            lhs = _mul(_mul(DG, za), _power([1, 0], k))
            rhs = _add(
                [K * c for c in za],
                [self.B / T * (1 - a) ** n * c for c in _mul([1, -1], _power([1, 0], n - 1))],
            )
        else:
            lhs = _mul(DG, _power([1, 0], k + 1))
            rhs = _add([K, 0], [self.B / T, -self.B / T])
        return _add(lhs, _mul(NG, rhs))

    def spectral_radius(self, K):
        roots = mp.polyroots(self.char_poly(mp.mpf(K))[::-1], maxsteps=800, extraprec=800, asc=True)
        return max(abs(r) for r in roots)


def _mul(a, b):
    out = [mp.mpf(0)] * (len(a) + len(b) - 1)
    for i, x in enumerate(a):
        for j, y in enumerate(b):
            out[i + j] += x * y
    return out


def _add(a, b):
    n = max(len(a), len(b))
    a = [mp.mpf(0)] * (n - len(a)) + list(a)
    b = [mp.mpf(0)] * (n - len(b)) + list(b)
    return [x + y for x, y in zip(a, b, strict=True)]


def _power(a, e):
    out = [mp.mpf(1)]
    for _ in range(e):
        out = _mul(out, a)
    return out


class MpElementsLoop(MpLoop):
    """The uncoupled loop of a device with a structural mode and/or amplifier lag."""

    def __init__(self, m, b, T, k, B, f0, n, mode_f_hz, mode_zeta, ratio, amp_bw_hz, dps=50):
        super().__init__(m, b, T, k, B, f0, n, dps=dps)
        m, b = self.m, self.b
        names = ["x1", "v1"]
        if mode_f_hz:
            names += ["x2", "v2"]
        if amp_bw_hz:
            names += ["F"]
        N = len(names)
        ix = {nm: i for i, nm in enumerate(names)}
        A = mp.zeros(N + 1, N + 1)  # last column/row: the held command u
        A[ix["x1"], ix["v1"]] = 1
        if mode_f_hz:
            r = mp.mpf(ratio)
            w = 2 * mp.pi * mp.mpf(mode_f_hz)
            mu = r * (1 - r) * m
            km, bm = w**2 * mu, 2 * mp.mpf(mode_zeta) * w * mu
            m1, m2 = (1 - r) * m, r * m
            A[ix["x2"], ix["v2"]] = 1
            for row, mass, sgn in (("v1", m1, 1), ("v2", m2, -1)):
                # spring and damper force on the motor side: km (x2 - x1) + bm (v2 - v1)
                A[ix[row], ix["x2"]] += sgn * km / mass
                A[ix[row], ix["x1"]] -= sgn * km / mass
                A[ix[row], ix["v2"]] += sgn * bm / mass
                A[ix[row], ix["v1"]] -= sgn * bm / mass
        else:
            m1 = m
        A[ix["v1"], ix["v1"]] -= b / m1
        if amp_bw_hz:
            wa = 2 * mp.pi * mp.mpf(amp_bw_hz)
            A[ix["v1"], ix["F"]] = 1 / m1
            A[ix["F"], ix["F"]] = -wa
            A[ix["F"], N] = wa
        else:
            A[ix["v1"], N] = 1 / m1
        big = mp.expm(A * self.T)
        self.Phi = big[:N, :N]
        self.Gam = big[:N, N]
        self.N = N
        # Faddeev-LeVerrier: det(zI - Phi) = sum c_i z^i, adj(zI - Phi) = sum M_j z^(N-1-j)
        M = mp.eye(N)
        coeffs = [mp.mpf(1)]
        num = []
        for j in range(1, N + 1):
            num.append((M * self.Gam)[0])  # C M_{j-1} Gamma, descending in z
            AM = self.Phi * M
            c = -sum(AM[i, i] for i in range(N)) / j
            coeffs.append(c)
            M = AM + c * mp.eye(N)
        self.DG = coeffs  # descending
        self.NG = num

    def G(self, z):
        return mp.polyval(self.NG[::-1], z, asc=True) / mp.polyval(self.DG[::-1], z, asc=True)
