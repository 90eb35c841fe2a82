"""Uncoupled stability ramp (Section VI-A) on the simulated Phantom: measured K_max
against the exact boundary of Inequality (21) and against the Coulomb-friction
describing-function correction at the impulse's amplitude.

Run with ``pytest -s`` to see the tables (Fig. 20's grid)."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from hapticrig.experiments import (
    StabilityRampOptions,
    boundary_mode,
    friction_corrected_boundary,
    measure_uncoupled_k_max,
    trials,
)

PHANTOM_TD5 = "sim://phantom?td=0.005"
FRICTIONLESS = "sim://phantom?td=0.005&c=0"
GRID = list(itertools.product((0.0, 0.5, 1.0), (20.0, 30.0, 50.0, 100.0), (1, 2, 3)))


def _table(title: str, results) -> None:
    print(f"\n{title}")
    print(
        f"{'B':>4s} {'f0':>5s} {'n':>2s} {'measured':>9s} {'(21)':>9s} {'ratio':>7s}"
        f" {'friction':>9s} {'ratio':>7s} {'V m/s':>6s} {'trials':>6s}"
    )
    for r in results:
        print(
            f"{r.B:4.1f} {r.f0:5.0f} {r.n:2d} {r.measured_K_max:9.3f} {r.predicted_K_max:9.3f}"
            f" {r.ratio:7.4f} {r.predicted_K_max_friction:9.3f} {r.ratio_friction:7.4f}"
            f" {r.oscillation_velocity_m_s:6.3f} {len(r.trials):6d}"
        )


@pytest.fixture(scope="module")
def frictionless_grid():
    return [measure_uncoupled_k_max(FRICTIONLESS, B, f0, n) for B, f0, n in GRID]


@pytest.fixture(scope="module")
def friction_grid():
    return [measure_uncoupled_k_max(PHANTOM_TD5, B, f0, n) for B, f0, n in GRID]


def test_frictionless_boundary_is_inequality_21(frictionless_grid) -> None:
    # Without friction the sampled plant is the linear discrete model of
    # Eqs. (10)-(12) plus a 52.5 um quantizer, whose bounded error cannot move
    # the boundary of a 30-70 mm oscillation: measured K_max = exact (21).
    _table("c = 0: measured K_max against Inequality (21)", frictionless_grid)
    for r in frictionless_grid:
        assert abs(r.ratio - 1.0) <= 0.005, r
        # the bracket really straddles the prediction's neighbourhood
        assert r.bracket[1] - r.bracket[0] <= 1e-3 * r.bracket[0]


def test_friction_lifts_boundary_to_the_describing_function_value(friction_grid) -> None:
    # Coulomb friction dissipates 4 c A per cycle, like extra damping
    # 4c/(pi V): the boundary rises above (21) and lands on the boundary with
    # b + 4c/(pi V) at the impulse-excited mode's velocity amplitude V.
    _table(
        "c = 0.11 N, v0 = 1 m/s: measured K_max against (21) and the friction-corrected boundary",
        friction_grid,
    )
    for r in friction_grid:
        assert r.ratio >= 0.995, r
        assert abs(r.ratio_friction - 1.0) <= 0.05, r


def test_friction_shift_scales_like_one_over_impulse_velocity() -> None:
    # K_max(b + 4c/(pi V)) - K_max(b) is nearly linear in the extra damping,
    # so the measured shift times v0 is constant when v0 doubles.
    B, f0, n = 0.5, 30.0, 2
    shifts = []
    for v0 in (1.0, 2.0, 4.0):
        r = measure_uncoupled_k_max(
            PHANTOM_TD5, B, f0, n, StabilityRampOptions(impulse_velocity_m_s=v0)
        )
        shifts.append((r.measured_K_max - r.predicted_K_max) * v0)
        print(f"v0 = {v0:g} m/s: shift {r.measured_K_max - r.predicted_K_max:.3f} N/m")
    assert np.ptp(shifts) <= 0.03 * np.mean(shifts)


@pytest.mark.parametrize("uri", [FRICTIONLESS, PHANTOM_TD5])
@pytest.mark.parametrize(("B", "f0", "n"), [(0.0, 50.0, 1), (0.5, 30.0, 2), (1.0, 20.0, 3)])
def test_mode_amplitude_matches_simulated_oscillation(uri: str, B: float, f0: float, n: int):
    # The friction correction is taken at the amplitude of the boundary mode
    # the impulse excites (linear loop with b + 4c/(pi V), projected initial
    # state). Two to four periods after the impulse (the loop's force pulse,
    # the velocity brake off as in the ramp) the simulated x_hat must
    # oscillate at that mode's position amplitude.
    model = trials.device_model(uri)
    v0 = 1.0
    fb = friction_corrected_boundary(model, B, f0, n, v0)
    mode = boundary_mode(
        model, fb.k_max_N_per_m, B, f0, n, v0, damping_Ns_per_m=model.b + fb.extra_damping_Ns_per_m
    )
    P = 1.0 / mode.frequency_hz
    rec = trials.run_at_gains(
        uri,
        K=fb.k_max_N_per_m,
        B=B,
        f0=f0,
        n=n,
        duration_s=5 * P,
        excitation=trials.Impulse(model.m * v0),
        velocity_brake=StabilityRampOptions().velocity_brake,  # as the ramp runs it
    )
    window = (rec.t > 2 * P) & (rec.t < 4 * P)
    amplitude = np.abs(rec.x_hat[window]).max()
    print(
        f"{uri} B={B} f0={f0} n={n}: {amplitude * 1e3:.3f} mm vs mode "
        f"{mode.position_amplitude_m * 1e3:.3f} mm, V = {fb.velocity_amplitude_m_s:.3f} m/s"
    )
    assert amplitude == pytest.approx(mode.position_amplitude_m, rel=0.01)


def test_ramp_walks_down_from_an_unstable_start_and_keeps_every_trial() -> None:
    # Starting above the boundary the ramp steps down until stable, then bisects.
    r = measure_uncoupled_k_max(
        FRICTIONLESS, 0.5, 50.0, 1, StabilityRampOptions(k_start_N_per_m=150.0, rel_tol=1e-3)
    )
    assert r.trials[0].K_N_per_m == 150.0 and r.trials[0].growing
    assert r.ratio == pytest.approx(1.0, abs=0.005)
    assert r.bracket[0] == max(t.K_N_per_m for t in r.trials if not t.growing)
    assert r.bracket[1] == min(t.K_N_per_m for t in r.trials if t.growing)


def test_bad_options_are_named() -> None:
    with pytest.raises(ValueError, match="impulse velocity must be positive, got -1"):
        measure_uncoupled_k_max(
            FRICTIONLESS, 0, 30, 1, StabilityRampOptions(impulse_velocity_m_s=-1.0)
        )
    with pytest.raises(ValueError, match="rel_tol must be in"):
        measure_uncoupled_k_max(FRICTIONLESS, 0, 30, 1, StabilityRampOptions(rel_tol=0.0))
    with pytest.raises(RuntimeError, match="used all 2 trials"):
        measure_uncoupled_k_max(FRICTIONLESS, 0, 30, 1, StabilityRampOptions(max_trials=2))


def test_friction_correction_vanishes_without_friction_and_checks_its_input() -> None:
    # With c = 0 the "corrected" boundary is (21) itself, and the excited mode
    # sits exactly on the unit circle there (|z| = 1).
    model = trials.device_model(FRICTIONLESS)
    fb = friction_corrected_boundary(model, 0.5, 30.0, 2, 1.0)
    assert fb.extra_damping_Ns_per_m == 0.0
    assert fb.k_max_N_per_m == pytest.approx(95.636, abs=1e-3)
    mode = boundary_mode(model, fb.k_max_N_per_m, 0.5, 30.0, 2, 1.0)
    assert mode.spectral_radius == pytest.approx(1.0, abs=1e-9)
    # linear in v0: twice the impulse, twice the mode
    assert boundary_mode(model, fb.k_max_N_per_m, 0.5, 30.0, 2, 2.0).velocity_amplitude_m_s == (
        pytest.approx(2 * mode.velocity_amplitude_m_s)
    )
    with pytest.raises(ValueError, match="impulse velocity v0 must be positive, got 0"):
        friction_corrected_boundary(model, 0.5, 30.0, 2, 0.0)
