"""Which oscillation amplitude an impulse excites at the stability boundary.

Coulomb friction c acts on an oscillation of velocity amplitude V like the
extra viscous damping 4c/(pi V) (its describing function). The stability ramp
excites the display with an impulse of initial velocity v0 and watches the
oscillation that follows, so the friction-corrected boundary must be taken at
the velocity amplitude V of *that* oscillation.

The choice made here, and why
-----------------------------
V is the velocity amplitude of the critical (boundary) mode of the linear
discrete model (Eqs. 10-12) that the impulse excites: the closed loop is
written in state space (ZOH-exact mass-damper with damping b + 4c/(pi V),
the law Q(z) as a state-space filter, the delay as k unit delays), started at
x = 0, x' = v0 with the law at rest; the initial state is projected onto the
eigenvectors and the velocity component of the dominant complex pair gives
V = beta v0. Every other mode of the loop decays much faster than the critical
one, so a few periods after the impulse the record *is* that mode, and V is
the amplitude the detector watches grow or decay. It is not simply v0: the
delay and the velocity filter shape the mode (beta ranges from 0.99 to
1.13 on the Phantom grid of Fig. 20). Because the correction itself depends on V and the
mode shape on the damping, V is found as the fixed point of

    V = beta(K_fc(V), b + 4c/(pi V)) v0,   K_fc(V) = K_max(b + 4c/(pi V)),

which converges in a few iterations (beta varies slowly with the damping).
The test ``test_mode_amplitude_matches_simulated_oscillation`` checks the
mode (its position amplitude V/w) against the oscillation the simulator
produces at the friction-corrected boundary: they agree to better than 1 %,
with and without friction, and the ramp's measured K_max lands on the
corrected boundary to 0.1 % on the whole Fig. 20 grid.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from ..analysis.quantization import coulomb_equivalent_damping
from ..analysis.stability import uncoupled_k_max
from ..analysis.transfer_function import spring_damper_q

__all__ = ["BoundaryMode", "boundary_mode", "friction_corrected_boundary", "FrictionBoundary"]


class BoundaryMode(NamedTuple):
    """The dominant closed-loop mode excited by an initial velocity.

    Attributes
    ----------
    velocity_amplitude_m_s : float
        Amplitude of the mode's velocity [m/s] at t = 0 (it then grows or
        decays with ``spectral_radius`` per sample).
    position_amplitude_m : float
        Amplitude of the mode's position [m].
    frequency_hz : float
        Mode frequency [Hz].
    spectral_radius : float
        |z| of the mode (1 on the stability boundary).
    """

    velocity_amplitude_m_s: float
    position_amplitude_m: float
    frequency_hz: float
    spectral_radius: float


def _controllable_form(
    num: np.ndarray, den: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Controllable canonical state space of num(z) / den(z), equal lengths, den[0] != 0.

    The same realization as ``scipy.signal.tf2ss`` (first row of A is
    ``-den[1:] / den[0]``, B the first unit vector, C = num[1:] - num[0] den[1:],
    D = num[0], after dividing both by den[0]), written out so that the ramp does
    not import scipy.signal (seconds on a loaded machine) for four lines.
    """
    if den[0] == 0.0:
        raise ValueError("the law's denominator has a zero leading coefficient; Q(z) is improper")
    num = num / den[0]
    den = den / den[0]
    order = den.size - 1
    A = np.zeros((order, order))
    if order:
        A[0, :] = -den[1:]
        A[1:, :-1] = np.eye(order - 1)
    Bq = np.zeros((order, 1))
    if order:
        Bq[0, 0] = 1.0
    Cq = (num[1:] - num[0] * den[1:]).reshape(1, order)
    Dq = np.array([[num[0]]])
    return A, Bq, Cq, Dq


def _closed_loop(model, K, B, f0, n, damping):
    from scipy import linalg

    m, T = float(model.m), float(model.T)
    k = int(model.delay_samples())  # raises for a fractional delay
    A = np.array([[0.0, 1.0], [0.0, -damping / m]])
    aug = np.zeros((3, 3))
    aug[:2, :2] = A * T
    aug[1, 2] = T / m
    big = linalg.expm(aug)
    Ad, Bd = big[:2, :2], big[:2, 2]
    q = spring_damper_q(K, B, f0, n, k, T)
    num, den = np.asarray(q.num, dtype=float), np.asarray(q.den, dtype=float)
    size = max(num.size, den.size)
    num = np.pad(num, (0, size - num.size))
    den = np.pad(den, (0, size - den.size))
    Aq, Bq, Cq, Dq = _controllable_form(num, den)
    nq = Aq.shape[0]
    # F = -(Cq w + Dq x); plant [x, v]; law state w driven by x.
    top = np.hstack([Ad - np.outer(Bd, [Dq[0, 0], 0.0]), -np.outer(Bd, Cq[0])])
    bottom = np.hstack([np.outer(Bq[:, 0], [1.0, 0.0]), Aq])
    return np.vstack([top, bottom]), nq


def boundary_mode(
    model, K: float, B: float, f0: float | None, n: int, v0_m_s: float, *, damping_Ns_per_m=None
) -> BoundaryMode:
    """The dominant mode of the linear loop started at x = 0, x' = v0.

    Parameters
    ----------
    model : hapticrig.DeviceModel
        m [kg], b [Ns/m], T [s], td [s] (whole samples).
    K, B : float
        Virtual stiffness [N/m] and damping [Ns/m].
    f0 : float or None
        Low-pass cut-off [Hz] (None or n = 0: unfiltered).
    n : int
        Filter order.
    v0_m_s : float
        Initial velocity [m/s] (impulse / m).
    damping_Ns_per_m : float, optional
        Plant damping [Ns/m]; default the model's b.

    Returns
    -------
    BoundaryMode
    """
    from scipy import linalg

    damping = float(model.b) if damping_Ns_per_m is None else float(damping_Ns_per_m)
    Acl, _nq = _closed_loop(model, K, B, f0, n, damping)
    lam, R = linalg.eig(Acl)
    s0 = np.zeros(Acl.shape[0])
    s0[1] = v0_m_s
    alpha = linalg.solve(R, s0.astype(complex))
    # the dominant complex pair (largest |z| among oscillatory modes)
    osc = np.flatnonzero(lam.imag > 1e-12)
    if osc.size == 0:
        raise ValueError(f"the loop at K = {K} N/m, B = {B} Ns/m has no oscillatory mode to excite")
    j = osc[np.argmax(np.abs(lam[osc]))]
    T = float(model.T)
    return BoundaryMode(
        velocity_amplitude_m_s=float(2.0 * abs(alpha[j] * R[1, j])),
        position_amplitude_m=float(2.0 * abs(alpha[j] * R[0, j])),
        frequency_hz=float(np.angle(lam[j]) / (2.0 * math.pi * T)),
        spectral_radius=float(abs(lam[j])),
    )


class FrictionBoundary(NamedTuple):
    """Friction-corrected uncoupled boundary at the impulse's amplitude.

    Attributes
    ----------
    k_max_N_per_m : float
        K_max with b replaced by b + 4c/(pi V) [N/m].
    velocity_amplitude_m_s : float
        V, the boundary mode's velocity amplitude [m/s] (the fixed point).
    extra_damping_Ns_per_m : float
        4c/(pi V) [Ns/m].
    beta : float
        V / v0.
    iterations : int
        Fixed-point iterations used.
    """

    k_max_N_per_m: float
    velocity_amplitude_m_s: float
    extra_damping_Ns_per_m: float
    beta: float
    iterations: int


def friction_corrected_boundary(
    model,
    B: float,
    f0: float | None,
    n: int,
    v0_m_s: float,
    *,
    rel_tol: float = 1e-6,
    max_iterations: int = 50,
) -> FrictionBoundary:
    """K_max corrected for Coulomb friction at the amplitude an impulse v0 excites.

    Parameters
    ----------
    model : hapticrig.DeviceModel
        Uses m, b, c, T, td.
    B : float
        Virtual damping [Ns/m].
    f0 : float or None
        Cut-off [Hz].
    n : int
        Filter order.
    v0_m_s : float
        Impulse's initial velocity [m/s], > 0.
    rel_tol : float
        Fixed-point stopping tolerance on V (relative).
    max_iterations : int
        Iteration cap.

    Returns
    -------
    FrictionBoundary
        With c = 0 this is the linear boundary (21) and V the linear mode amplitude.
    """
    if not v0_m_s > 0 or not math.isfinite(v0_m_s):
        raise ValueError(f"impulse velocity v0 must be positive, got {v0_m_s} m/s")
    c, b = float(model.c), float(model.b)
    V = v0_m_s
    extra = 0.0
    k_fc = uncoupled_k_max(model, B, f0, n)
    for it in range(1, max_iterations + 1):
        extra = coulomb_equivalent_damping(c, V) if c > 0 else 0.0
        k_fc = uncoupled_k_max(model, B, f0, n, extra_damping=extra)
        mode = boundary_mode(model, k_fc, B, f0, n, v0_m_s, damping_Ns_per_m=b + extra)
        V_new = mode.velocity_amplitude_m_s
        done = abs(V_new - V) <= rel_tol * V
        V = V_new
        if done or c == 0:
            extra = coulomb_equivalent_damping(c, V) if c > 0 else 0.0
            k_fc = uncoupled_k_max(model, B, f0, n, extra_damping=extra)
            return FrictionBoundary(k_fc, V, extra, V / v0_m_s, it)
    raise ArithmeticError(
        f"friction-corrected boundary did not converge in {max_iterations} iterations "
        f"(B = {B} Ns/m, f0 = {f0} Hz, n = {n}, v0 = {v0_m_s} m/s, last V = {V} m/s)"
    )
