"""One experiment trial (python/hapticrig/experiments/trials.py): the same loop everywhere.

A trial is hapticrig.run_law on every device: here on simulated devices with
the lockstep clock, with the loop's safety monitor and its open-loop
force-pulse impulse. The physics of the pulse, the agreement with the
simulator's initial-velocity impulse (asked for by name) and the safety
monitor's stop are checked; the same path on hid:// is
tests/cpp/experiments/hid_experiments.py (emulated hidraw rig).
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from hapticrig.analysis.stability import uncoupled_k_max
from hapticrig.experiments import (
    Impulse,
    InitialVelocity,
    PrimedUser,
    ScriptedUserOnHardware,
    StabilityRampOptions,
    TrialSettings,
    device_model,
    measure_uncoupled_k_max,
    run_at_gains,
    run_malicious_touch,
    trial_settings,
)
from hapticrig.experiments.detectors import detect_envelope_growth


def no_safety(options) -> None:
    """Safety off for the physics checks (brake and growth detector would shape the motion)."""
    options.safety.velocity_limit_m_s = 0.0
    options.safety.instability.enabled = False


def _model_file(tmp_path, **over) -> str:
    d = {
        "schema": "hapticrig.device_model/1",
        "name": "trial-test",
        "m_kg": 0.1,
        "b_Ns_per_m": 0.1,
        "c_N": 0.0,
        "delta_m": 2.5e-5,
        "T_s": 0.001,
        "td_s": 0.002,
        "max_force_N": 0.0,
    }
    d.update(over)
    path = tmp_path / "model.json"
    path.write_text(json.dumps(d))
    return str(path)


def test_scripted_users_and_initial_velocity_are_refused_on_a_rig(tmp_path) -> None:
    dev = f"hid://1209:4852/EMU0001#model={_model_file(tmp_path)}"
    with pytest.raises(ScriptedUserOnHardware, match=r"simulator scene elements.*--duration"):
        run_malicious_touch(dev, 100.0, 0.2, 30.0, 1, PrimedUser())
    with pytest.raises(ScriptedUserOnHardware, match=r"record a real person's touch"):
        run_at_gains(dev, K=100, B=0, f0=30, n=1, duration_s=1, scene={"m_h": 0.1})
    with pytest.raises(ScriptedUserOnHardware, match=r"initial-velocity impulse is a simulator-"):
        run_at_gains(dev, K=100, B=0, f0=30, n=1, duration_s=1, excitation=InitialVelocity(0.1))
    assert issubclass(ScriptedUserOnHardware, ValueError)


@pytest.mark.parametrize(("max_force_N", "ticks"), [(0.0, 1), (8.0, 1), (2.0, 3)])
def test_the_pulse_gives_the_impulse_velocity_within_the_force_limit(
    tmp_path, max_force_N: float, ticks: int
) -> None:
    # Free mass (no law, no damping, no friction): after the pulse of J = 5 mN s
    # (5 N for one 1 ms sample; spread over 3 samples at 5/3 N under a 2 N limit)
    # it coasts at v = J / m = 0.05 m/s, as the initial-velocity impulse would.
    uri = "sim://" + _model_file(tmp_path, b_Ns_per_m=0.0, td_s=0.0)

    def limit(options) -> None:
        no_safety(options)
        options.safety.max_force_N = max_force_N

    with trial_settings(TrialSettings(loop=limit)):
        rec = run_at_gains(
            uri, K=0.0, B=0.0, f0=30.0, n=1, duration_s=0.5, excitation=Impulse(5e-3)
        )
    assert rec.stop_reason == "completed"
    assert rec.pulse_ticks == ticks
    assert rec.pulse_force_N * ticks * 1e-3 == pytest.approx(5e-3, rel=1e-12)
    assert np.all(rec.F_a[:ticks] == rec.pulse_force_N) and np.all(rec.F_a[ticks:] == 0.0)
    late = rec.t > 0.1
    slope = np.polyfit(rec.t[late], rec.x_hat[late], 1)[0]
    assert slope == pytest.approx(0.05, rel=2e-3)  # Δ = 25 µm on 20 mm of travel


def _grows(record, model, period_s: float) -> bool:
    return detect_envelope_growth(
        record.t,
        record.x_hat,
        period_s=period_s,
        skip_s=2 * period_s,
        window_periods=2.0,
        margin=1e-4,
        floor_m=0.1e-3,
        hysteresis_m=2 * float(model.delta),
    ).growing


def test_pulse_and_initial_velocity_give_the_same_verdicts_around_the_boundary(
    tmp_path,
) -> None:
    # Eq. (15) at 0.97 and 1.03 of the linear boundary (21) of a frictionless
    # device: with the force pulse J and with the initial velocity J/m (the
    # sim-only excitation, asked for by name) the loop decays below and grows above.
    uri = "sim://" + _model_file(tmp_path)
    model = device_model(uri)
    B, f0, n = 0.5, 50.0, 1
    k_max = uncoupled_k_max(model, B, f0, n)
    period_s = 1.0 / 7.72  # the boundary mode's period (phase crossover ~7.72 Hz)
    v0 = 0.05
    verdicts = {}
    with trial_settings(TrialSettings(loop=no_safety)):
        for factor in (0.97, 1.03):
            K = factor * k_max
            pulse = run_at_gains(
                uri, K=K, B=B, f0=f0, n=n, duration_s=4.0, excitation=Impulse(model.m * v0)
            )
            start = run_at_gains(
                uri, K=K, B=B, f0=f0, n=n, duration_s=4.0, excitation=InitialVelocity(v0)
            )
            assert pulse.pulse_ticks == 1 and pulse.stop_reason == "completed"
            assert start.pulse_ticks == 0 and start.F_a[0] != pulse.F_a[0]
            verdicts[factor] = (_grows(pulse, model, period_s), _grows(start, model, period_s))
    assert verdicts == {0.97: (False, False), 1.03: (True, True)}


def test_the_safety_monitor_ends_a_growing_trial_and_the_record_keeps_the_growth(
    tmp_path,
) -> None:
    # At 1.3 K_max the 7.7 Hz oscillation grows about 2.5x per second; the
    # loop's instability detector, with windows of 0.5 s (a few periods: its
    # 0.1 s default is shorter than this mode's period), stops the run and
    # zeroes the force. The record up to the stop is returned and shows the growth.
    uri = "sim://" + _model_file(tmp_path)
    model = device_model(uri)
    k_max = uncoupled_k_max(model, 0.5, 50.0, 1)

    def detector(options) -> None:
        options.safety.velocity_limit_m_s = 0.0
        options.safety.instability.window_s = 0.5

    with trial_settings(TrialSettings(loop=detector)):
        rec = run_at_gains(
            uri, K=1.3 * k_max, B=0.5, f0=50.0, n=1, duration_s=10.0, excitation=Impulse(0.02)
        )
    assert rec.stop_reason == "instability"
    assert rec.t[-1] < 9.0
    assert _grows(rec, model, 1.0 / 7.7)


def test_validate_on_hardware_explains_the_recorded_touch(capsys) -> None:
    from hapticrig.cli import main

    argv = ["validate", "--device", "hid://1209:4852/EMU0001", "--model", "phantom"]
    argv += ["--experiment", "malicious-touch", "--B", "0.2", "--f0", "30", "--n", "1"]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "simulator scene elements and run on sim:// only" in err
    assert "give --duration SECONDS and --K for the recording" in err


def test_the_stability_ramp_with_pulse_and_initial_velocity_agree(tmp_path) -> None:
    # The unchanged experiment with its impulse as the loop's force pulse
    # (default, every device) and as the simulator's initial velocity: the
    # same K_max to the bisection's tolerance, both at the exact boundary (21)
    # of this frictionless device.
    uri = "sim://" + _model_file(tmp_path)
    o = StabilityRampOptions(impulse_velocity_m_s=0.05, rel_tol=0.01, start_fraction=0.95)
    with trial_settings(TrialSettings(loop=no_safety)):
        pulse = measure_uncoupled_k_max(uri, 0.5, 50.0, 1, o)
        start = measure_uncoupled_k_max(
            uri, 0.5, 50.0, 1, o._replace(excitation="initial-velocity")
        )
    print(
        f"\nK_max: force pulse {pulse.measured_K_max:.3f}, initial velocity "
        f"{start.measured_K_max:.3f}, (21) {pulse.predicted_K_max:.3f} N/m"
    )
    assert pulse.measured_K_max == pytest.approx(start.measured_K_max, rel=0.01)
    assert pulse.ratio == pytest.approx(1.0, abs=0.01)
    assert not math.isnan(pulse.measured_K_max)


def test_an_unknown_excitation_is_named() -> None:
    with pytest.raises(ValueError, match=r"excitation 'kick' is not known; use one of force-pulse"):
        measure_uncoupled_k_max(
            "sim://phantom", 0.5, 30.0, 1, StabilityRampOptions(excitation="kick")
        )


def test_a_trial_keeps_the_loops_records_without_assembling_them() -> None:
    # A trial keeps only the record columns it needs; t, x_hat and F_a are the
    # values of the full records of the same run, bit for bit (here a primed
    # malicious touch: quantized positions, friction, the hand spring).
    from hapticrig.control import SpringDamperLaw
    from hapticrig.device import DeviceSpec
    from hapticrig.loop import LoopOptions, run_law

    spec = DeviceSpec.parse("sim://phantom?delta=1.5e-3")
    model = spec.model()
    scene = PrimedUser(offset_m=1e-6).scene(model, spec.kappa(), 120.0)
    rec = run_at_gains(spec, K=120.0, B=0.2, f0=30.0, n=1, duration_s=1.0, scene=scene)
    law = SpringDamperLaw(K=120.0, B=0.2, f0=30.0, n=1, k=0, T=float(model.T))
    full = run_law(spec.with_keys(scene), law, LoopOptions(duration_s=1.0)).records
    assert full is not None and rec.t.size == full.size == 1000
    assert rec.t.tobytes() == (full["tick"].astype(np.float64) * float(model.T)).tobytes()
    assert rec.x_hat.tobytes() == full["x_hat_m"].tobytes()
    assert rec.F_a.tobytes() == full["force_command_N"].tobytes()
