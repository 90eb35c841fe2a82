"""The control laws' Python surface (python/hapticrig/control.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hapticrig.analysis.transfer_function import lti_q, spring_damper_q
from hapticrig.control import ControlLaw, LtiLaw, SpringDamperLaw, VirtualWall


@pytest.mark.parametrize(
    ("K", "B", "f0", "n", "k"),
    [
        (1000.0, 5.0, 50.0, 2, 3),
        (300.0, 0.5, 30.0, 1, 5),
        (150.0, 0.2, 30.0, 0, 0),
        (500.0, 0.0, 20.0, 4, 2),
        (2000.0, 1.0, 100.0, 4, 0),
    ],
)
def test_law_impulse_response_is_the_analysis_q(
    K: float, B: float, f0: float, n: int, k: int
) -> None:
    # Simulation and prediction share one Q(z) of Eq. (15): q(j) agree to 1e-12.
    law = SpringDamperLaw(K=K, B=B, f0=f0, n=n, k=k, T=1e-3)
    q_sim = law.impulse_response(400)
    q_ana = spring_damper_q(K=K, B=B, f0=f0 if n else None, n=n, k=k, T=1e-3).impulse_response(400)
    assert np.max(np.abs(q_sim - q_ana)) <= 1e-12 * np.max(np.abs(q_ana))


def test_lti_law_matches_the_analysis_general_law() -> None:
    num, den = np.array([300.0, -250.0, 40.0]), np.array([1.0, -0.6, 0.25])
    q_sim = LtiLaw.from_tf(num, den).impulse_response(200)
    q_ana = lti_q(num, den, 1e-3).impulse_response(200)
    assert np.max(np.abs(q_sim - q_ana)) <= 1e-12 * np.max(np.abs(q_ana))


def test_spring_pushes_back_and_named_arguments_read_back() -> None:
    law = SpringDamperLaw(K=100.0, B=2.0, f0=30.0, n=1, k=0, T=1e-3)
    assert (law.K, law.B, law.f0, law.n, law.k, law.T) == (100.0, 2.0, 30.0, 1, 0, 1e-3)
    assert SpringDamperLaw(K=100.0).update(0.01) == pytest.approx(-1.0)
    assert math.isnan(SpringDamperLaw(K=100.0).velocity_estimate())  # B = 0: no filter


def test_wall_pushes_only_inside() -> None:
    wall = VirtualWall(K=1000.0, wall_position=0.01)
    assert wall.update(0.0) == 0.0
    assert wall.update(0.011) == pytest.approx(-1.0)


def test_bad_parameters_name_the_value() -> None:
    with pytest.raises(ValueError, match=r"low-pass cut-off f0 must be positive.*got -5 Hz"):
        SpringDamperLaw(K=100.0, B=1.0, f0=-5.0, n=2)
    with pytest.raises(ValueError, match=r"filter order n must be in \[0, 16\], got 17"):
        SpringDamperLaw(K=100.0, B=1.0, f0=30.0, n=17)
    with pytest.raises(ValueError, match="wall direction must be"):
        VirtualWall(K=1.0, direction=0)


def test_python_subclass_is_a_law() -> None:
    class Spring(ControlLaw):
        def __init__(self) -> None:
            super().__init__()

        def update(self, x_hat: float) -> float:
            return -50.0 * x_hat

        def reset(self) -> None:
            pass

    assert Spring().update(0.02) == pytest.approx(-1.0)
