"""The discrete control law Q(z): the spring-damper law of Eqs. (2), (3), (15) and
any causal LTI law, as transfer functions in z^-1 with exact impulse responses.

The spring-damper law renders a virtual spring K [N/m] and damper B [Ns/m] from the
sampled position through the back difference D(z) = (z - 1)/(T z) (Eq. 2) and n
first-order low-pass filters H(z) = (1 - a) z / (z - a), a = exp(-w0 T) (Eq. 3),
delayed by k samples (Eq. 15)::

    Q(z) = [K + B D(z) H(z)^n] z^-k

Sign convention: Q maps measured position x [m] to actuator force F_a [N] that
opposes it, m x'' + b x' = F_h - F_a (so a positive K is a restoring spring).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.polynomial import polynomial as npoly

from . import _validate as v

__all__ = ["LTIQ", "SpringDamperQ", "lti_q", "spring_damper_q"]


class LTIQ:
    """A causal LTI control law Q(z) = num(z^-1) / den(z^-1).

    Parameters
    ----------
    num, den : array_like
        Coefficients in ascending powers of z^-1 (``num[i]`` multiplies z^-i),
        force per position [N/m]. ``den[0]`` must be non-zero; the law is
        normalized so ``den[0] == 1``.
    T : float
        Sample period [s].
    """

    def __init__(self, num: np.ndarray, den: np.ndarray, T: float) -> None:
        num = np.atleast_1d(np.asarray(num, dtype=float))
        den = np.atleast_1d(np.asarray(den, dtype=float))
        if num.ndim != 1 or den.ndim != 1 or num.size == 0 or den.size == 0:
            raise ValueError("num and den must be non-empty 1-D coefficient arrays in z^-1")
        if not (np.all(np.isfinite(num)) and np.all(np.isfinite(den))):
            raise ValueError(f"Q(z) coefficients must be finite, got num={num}, den={den}")
        if den[0] == 0.0:
            raise ValueError(
                f"den[0] must be non-zero for a causal law Q(z) in z^-1, got den={den.tolist()}"
            )
        self.T = v.positive(T, "sample period T", "s")
        self.num = num / den[0]
        self.den = den / den[0]

    # -- evaluation -------------------------------------------------------------------
    def at(self, z: complex | np.ndarray) -> np.ndarray:
        """Q evaluated at complex ``z`` (any shape)."""
        zi = 1.0 / np.asarray(z, dtype=complex)
        return npoly.polyval(zi, self.num) / npoly.polyval(zi, self.den)

    def freq_response(self, w: float | np.ndarray) -> np.ndarray:
        """Q(e^{j w T}) for angular frequency ``w`` [rad/s] (any shape) [N/m]."""
        return self.at(np.exp(1j * np.asarray(w, dtype=float) * self.T))

    def impulse_response(self, n_samples: int) -> np.ndarray:
        """q(0), ..., q(n_samples - 1) [N/m] by the difference-equation recursion."""
        x = np.zeros(int(n_samples))
        if x.size:
            x[0] = 1.0
        from scipy import signal

        return signal.lfilter(self.num, self.den, x)

    def poles(self) -> np.ndarray:
        """Poles of Q in the z-plane."""
        return np.roots(np.trim_zeros(self.den, "b")) if self.den.size > 1 else np.array([])

    def is_stable(self) -> bool:
        """True when every pole of Q lies strictly inside the unit circle."""
        p = self.poles()
        return bool(p.size == 0 or np.max(np.abs(p)) < 1.0)

    def dc_gain(self) -> float:
        """Q(1) [N/m]: the static stiffness of the law."""
        return float(np.sum(self.num) / np.sum(self.den))

    def dc_slope(self) -> float:
        """dQ/dz at z = 1 [N/m]; used for the w -> 0 limit of Inequality (13)."""
        n1 = np.sum(np.arange(self.num.size) * self.num)
        d1 = np.sum(np.arange(self.den.size) * self.den)
        n0, d0 = np.sum(self.num), np.sum(self.den)
        # Q(z) = N(x)/D(x), x = 1/z, dx/dz = -1 at z = 1.
        return float(-(n1 * d0 - n0 * d1) / d0**2)

    def baf_sum(self) -> float:
        """|Q|_BAF of Eq. (51), the signed back-and-forth sum, equal to Q(-1) [N/m]."""
        return float(np.real(self.at(-1.0)))

    def __repr__(self) -> str:
        return (
            f"{type(self).__name__}(num={self.num.tolist()}, den={self.den.tolist()}, T={self.T})"
        )


class SpringDamperQ(LTIQ):
    """The spring-damper law Q(z) = [K + B D(z) H(z)^n] z^-k of Eq. (15).

    Use :func:`spring_damper_q` to build one. Evaluations use the factored form
    (with ``expm1`` for the factors near z = 1), not the expanded polynomials, so
    they stay accurate for fast sampling and low cut-off frequencies.

    Attributes
    ----------
    K : float
        Virtual stiffness [N/m].
    B : float
        Virtual damping [Ns/m].
    f0 : float or None
        Low-pass cut-off [Hz]; None when n == 0.
    n : int
        Filter order (0 = no filter).
    k : int
        Delay [samples].
    a : float
        Filter pole exp(-w0 T) (0 when n == 0).
    one_minus_a : float
        1 - a computed without cancellation.
    """

    def __init__(self, K: float, B: float, f0: float | None, n: int, k: int, T: float) -> None:
        self.K = v.finite(K, "virtual stiffness K", "N/m")
        self.B = v.finite(B, "virtual damping B", "Ns/m")
        self.n = v.filter_order(n)
        self.f0 = v.cutoff(f0, self.n)
        k_f = v.finite(k, "delay k", "samples")
        if k_f < 0 or k_f != int(k_f):
            raise ValueError(f"delay k must be a whole number of samples >= 0, got {k!r}")
        self.k = int(k_f)
        T = v.positive(T, "sample period T", "s")
        if self.n > 0:
            assert self.f0 is not None
            x = 2.0 * math.pi * self.f0 * T
            self.a = math.exp(-x)
            self.one_minus_a = -math.expm1(-x)
        else:
            self.a = 0.0
            self.one_minus_a = 1.0
        num, den = self._expanded(T)
        super().__init__(num, den, T)

    @property
    def w0(self) -> float | None:
        """Cut-off 2 pi f0 [rad/s], None without a filter."""
        return None if self.f0 is None else 2.0 * math.pi * self.f0

    def _expanded(self, T: float) -> tuple[np.ndarray, np.ndarray]:
        lp = np.array([1.0, -self.a])  # 1 - a z^-1
        den = npoly.polypow(lp, self.n) if self.n else np.array([1.0])
        spring = self.K * den
        damper = (self.B / T) * self.one_minus_a**self.n * np.array([1.0, -1.0])
        body = npoly.polyadd(spring, damper)
        num = np.concatenate([np.zeros(self.k), body])
        return num, den

    # -- exact, cheap evaluations ------------------------------------------------------
    def damper_impulse_response(self, n_samples: int) -> np.ndarray:
        """g(j) of D(z) H(z)^n (no delay, unit damping) [1/s], by first-order recursions."""
        x = np.zeros(int(n_samples))
        if x.size == 0:
            return x
        x[0] = 1.0 / self.T
        if x.size > 1:
            x[1] = -1.0 / self.T
        from scipy import signal

        for _ in range(self.n):
            x = signal.lfilter([self.one_minus_a], [1.0, -self.a], x)
        return x

    def impulse_response(self, n_samples: int) -> np.ndarray:
        """q(0), ..., q(n_samples - 1) [N/m]: K at sample k plus B g(j - k).

        Computed by the cascade the real-time law runs (difference, then n
        first-order sections, then the delay), so it matches a C++ implementation
        of the same recursions to rounding.
        """
        n_samples = int(n_samples)
        q = np.zeros(n_samples)
        if n_samples > self.k:
            body = self.B * self.damper_impulse_response(n_samples - self.k)
            body[0] += self.K
            q[self.k :] = body
        return q

    def freq_response(self, w: float | np.ndarray) -> np.ndarray:
        """Q(e^{j w T}) [N/m] for ``w`` [rad/s], from the factored form."""
        theta = np.asarray(w, dtype=float) * self.T
        return self.at_theta(theta)

    def at_theta(self, theta: np.ndarray) -> np.ndarray:
        """Q(e^{j theta}) for normalized frequency ``theta`` = w T [rad]."""
        theta = np.asarray(theta, dtype=float)
        W = np.expm1(1j * theta)  # z - 1, accurate near z = 1
        z = 1.0 + W
        damper = W / (self.T * z)
        if self.n:
            damper = damper * (self.one_minus_a * z / (W + self.one_minus_a)) ** self.n
        return np.exp(-1j * self.k * theta) * (self.K + self.B * damper)

    def at(self, z: complex | np.ndarray) -> np.ndarray:
        z = np.asarray(z, dtype=complex)
        damper = (z - 1.0) / (self.T * z)
        if self.n:
            damper = damper * (self.one_minus_a * z / ((z - 1.0) + self.one_minus_a)) ** self.n
        return z ** (-self.k) * (self.K + self.B * damper)

    def damper_baf(self) -> float:
        """D(-1) H(-1)^n = (2/T) tanh(w0 T / 2)^n [1/s]."""
        t = self.one_minus_a / (1.0 + self.a) if self.n else 1.0
        return 2.0 / self.T * t**self.n

    def baf_sum(self) -> float:
        """|Q|_BAF = Q(-1) = (-1)^k [K + (2 B / T) tanh(w0 T/2)^n] [N/m] (Eq. 51)."""
        return (-1.0) ** self.k * (self.K + self.B * self.damper_baf())

    def damper_l1_parts(self) -> tuple[float, float]:
        """(g(0), sum_{j>=1} |g(j)|) of the damper kernel g = D H^n [1/s], exact.

        The impulse response h of H^n is the negative-binomial sequence
        (1-a)^n C(j+n-1, n-1) a^j, which is unimodal; g(j) = (h(j) - h(j-1))/T,
        so sum_j |g(j)| = 2 max_j h(j) / T exactly (no truncation).
        """
        T = self.T
        if self.n == 0:
            return 1.0 / T, 1.0 / T
        h0 = self.one_minus_a**self.n
        hmax = _negbin_max(self.n, self.a, self.one_minus_a)
        return h0 / T, (2.0 * hmax - h0) / T

    def l1_norm(self) -> float:
        """||Q||_l1 = |K + B g(0)| + |B| sum_{j>=1} |g(j)| [N/m], exact (Eq. 45)."""
        g0, tail = self.damper_l1_parts()
        return abs(self.K + self.B * g0) + abs(self.B) * tail

    def dc_slope(self) -> float:
        # Q = z^-k K + z^-k B D H^n; D(1) = 0, D'(1) = 1/T, H(1) = 1.
        return -self.k * self.K + self.B / self.T

    def dc_gain(self) -> float:
        return self.K

    def __repr__(self) -> str:
        return (
            f"SpringDamperQ(K={self.K}, B={self.B}, f0={self.f0}, n={self.n}, "
            f"k={self.k}, T={self.T})"
        )


def _negbin_max(n: int, a: float, one_minus_a: float) -> float:
    """max_j (1-a)^n C(j+n-1, n-1) a^j, evaluated in logs around the mode."""
    if n == 1 or a == 0.0:
        return one_minus_a**n
    mode = (n - 1) * a / one_minus_a
    la, l1a = math.log(a), math.log(one_minus_a)
    best = 0.0
    for j in {max(0, math.floor(mode) + d) for d in (-1, 0, 1, 2)}:
        lh = n * l1a + math.lgamma(j + n) - math.lgamma(j + 1) - math.lgamma(n) + j * la
        best = max(best, math.exp(lh))
    return best


def spring_damper_q(
    K: float, B: float, f0: float | None, n: int, k: int, T: float
) -> SpringDamperQ:
    """The virtual spring-damper law of Eq. (15).

    Parameters
    ----------
    K : float
        Virtual stiffness [N/m].
    B : float
        Virtual damping [Ns/m].
    f0 : float or None
        Low-pass cut-off frequency [Hz] (w0 = 2 pi f0); None when ``n == 0``.
    n : int
        Number of first-order low-pass filters (0 = unfiltered back difference).
    k : int
        Delay in samples (t_d = k T).
    T : float
        Sample period [s].

    Returns
    -------
    SpringDamperQ
        The law, with ``num``/``den`` in z^-1, ``impulse_response``,
        ``freq_response``, ``l1_norm`` and ``baf_sum``.

    Examples
    --------
    >>> q = spring_damper_q(K=1000.0, B=5.0, f0=50.0, n=2, k=3, T=1e-3)
    >>> q.impulse_response(5)[3] == q.K + q.B * q.damper_impulse_response(1)[0]
    True
    """
    return SpringDamperQ(K, B, f0, n, k, T)


def lti_q(num: np.ndarray, den: np.ndarray, T: float) -> LTIQ:
    """A general causal LTI law Q(z) = num(z^-1)/den(z^-1) [N/m], sample period T [s]."""
    return LTIQ(num, den, T)
