"""Experiment trials through the real-time loop (the hardware path), checked on sim://.

The hardware path (`device_trials.run_device_trial`) runs the C++ paced loop
with its safety monitor and an open-loop force-pulse impulse; here it runs on
a simulated device with the lockstep clock, so the physics of the pulse and
the stability verdicts can be checked against the initial-velocity form the
simulator experiments use. The same path on hid:// (hidapi, emulated hidraw
rig) is tests/cpp/experiments/hid_experiments.py, run by ctest under
umockdev-wrapper.
"""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

from hapticrig.analysis.stability import uncoupled_k_max
from hapticrig.experiments import PrimedUser, run_malicious_touch
from hapticrig.experiments.detectors import detect_envelope_growth
from hapticrig.experiments.device_trials import (
    DeviceTrialSettings,
    ScriptedUserOnHardware,
    device_trial_settings,
    hardware_model,
    run_device_trial,
    split_model,
)
from hapticrig.experiments.trials import device_model, run_spring_damper
from hapticrig.runner import LoopSettings

# Safety off for the physics checks (the brake at 1 m/s and the force-growth
# detector would shape the trajectory); the force limit of the pulse is explicit.
NO_SAFETY = LoopSettings(velocity_limit_m_s=0.0, instability_detector=False)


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


def test_split_model_reads_the_fragment_and_names_the_fix() -> None:
    assert split_model("hid://1209:4852/EMU0001#model=/x/m.json") == (
        "hid://1209:4852/EMU0001",
        "/x/m.json",
    )
    assert split_model("hid://1209:4852") == ("hid://1209:4852", None)
    with pytest.raises(ValueError, match=r"'hid://1209:4852#model=FILE.json'"):
        split_model("hid://1209:4852#gains=3")


def test_a_real_device_without_a_model_gets_a_clear_error() -> None:
    with pytest.raises(ValueError, match=r"reports no model.*#model=FILE.json"):
        hardware_model("hid://1209:4852/EMU0001")
    with pytest.raises(ValueError, match=r"reports no model"):
        device_model("usb://1209:4852")


def test_the_model_of_a_real_device_comes_from_the_fragment(tmp_path) -> None:
    path = _model_file(tmp_path, m_kg=0.123)
    assert device_model(f"hid://1209:4852/EMU0001#model={path}").m == pytest.approx(0.123)


def test_scripted_users_are_refused_on_hardware_with_the_recording_route(tmp_path) -> None:
    dev = f"hid://1209:4852/EMU0001#model={_model_file(tmp_path)}"
    with pytest.raises(ScriptedUserOnHardware, match=r"simulator scene elements.*--duration"):
        run_malicious_touch(dev, 100.0, 0.2, 30.0, 1, PrimedUser())
    with pytest.raises(ScriptedUserOnHardware, match=r"record a real person's touch"):
        run_spring_damper(dev, K=100, B=0, f0=30, n=1, duration_s=1, scene={"m_h": 0.1})
    assert issubclass(ScriptedUserOnHardware, ValueError)


@pytest.mark.parametrize(("max_force_N", "ticks"), [(0.0, 1), (8.0, 1), (2.0, 3)])
def test_the_pulse_gives_the_impulse_velocity_within_the_force_limit(
    tmp_path, max_force_N: float, ticks: int
) -> None:
    # Free mass (no law, no damping, no friction): after the pulse of J = 5 mN s
    # (5 N for one 1 ms sample; spread over 3 samples at 5/3 N under a 2 N limit)
    # it coasts at v = J / m = 0.05 m/s, as the initial-velocity impulse would.
    uri = "sim://" + _model_file(tmp_path, b_Ns_per_m=0.0, td_s=0.0)
    settings = DeviceTrialSettings(
        clock="lockstep", loop=dataclasses.replace(NO_SAFETY, max_force_N=max_force_N)
    )
    with device_trial_settings(settings):
        rec = run_device_trial(uri, K=0.0, B=0.0, f0=30.0, n=1, duration_s=0.5, impulse_Ns=5e-3)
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
    # device: the paced loop with the pulse excitation and the lockstep
    # simulator with the initial velocity J/m both decay below and grow above.
    uri = "sim://" + _model_file(tmp_path)
    model = device_model(uri)
    B, f0, n = 0.5, 50.0, 1
    k_max = uncoupled_k_max(model, B, f0, n)
    period_s = 1.0 / 7.72  # the boundary mode's period (phase crossover ~7.72 Hz)
    impulse = float(model.m) * 0.05
    verdicts = {}
    with device_trial_settings(DeviceTrialSettings(clock="lockstep", loop=NO_SAFETY)):
        for factor in (0.97, 1.03):
            K = factor * k_max
            loop = run_device_trial(uri, K=K, B=B, f0=f0, n=n, duration_s=4.0, impulse_Ns=impulse)
            sim = run_spring_damper(uri, K=K, B=B, f0=f0, n=n, duration_s=4.0, impulse_Ns=impulse)
            assert loop.pulse_ticks == 1 and loop.stop_reason == "completed"
            assert math.isnan(loop.x[0]) and not math.isnan(sim.x[0])
            verdicts[factor] = (_grows(loop, model, period_s), _grows(sim, model, period_s))
    assert verdicts == {0.97: (False, False), 1.03: (True, True)}


def test_the_safety_monitor_ends_a_growing_trial_and_the_record_keeps_the_growth(
    tmp_path,
) -> None:
    # At 1.3 K_max the 7.7 Hz oscillation grows about 2.5x per second; the
    # loop's instability detector (on by default on hardware), with windows of
    # 0.5 s (a few periods: its 0.1 s default is shorter than this mode's
    # period), stops the run and zeroes the force. The record up to the stop is
    # returned and still shows the growth.
    uri = "sim://" + _model_file(tmp_path)
    model = device_model(uri)
    k_max = uncoupled_k_max(model, 0.5, 50.0, 1)
    loop = LoopSettings(velocity_limit_m_s=0.0, instability_window_s=0.5)
    settings = DeviceTrialSettings(clock="lockstep", loop=loop)
    with device_trial_settings(settings):
        rec = run_device_trial(
            uri, K=1.3 * k_max, B=0.5, f0=50.0, n=1, duration_s=10.0, impulse_Ns=0.1 * 0.2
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


def test_the_stability_ramp_through_the_loop_path_on_sim_matches_the_simulator(tmp_path) -> None:
    # The unchanged experiment, once on the simulator's lockstep run (initial
    # velocity J/m) and once through the hardware path (paced-loop code on the
    # lockstep clock, force pulse, log file): the same K_max to the bisection's
    # tolerance, both at the exact boundary (21) of this frictionless device.
    from hapticrig.experiments import StabilityRampOptions, measure_uncoupled_k_max

    uri = "sim://" + _model_file(tmp_path)
    o = StabilityRampOptions(impulse_velocity_m_s=0.05, rel_tol=0.01, start_fraction=0.95)
    plain = measure_uncoupled_k_max(uri, 0.5, 50.0, 1, o)
    settings = DeviceTrialSettings(loop=NO_SAFETY, simulated_via_loop=True)
    with device_trial_settings(settings):
        loop = measure_uncoupled_k_max(uri, 0.5, 50.0, 1, o)
    print(
        f"\nK_max: simulator {plain.measured_K_max:.3f}, loop path {loop.measured_K_max:.3f}, "
        f"(21) {plain.predicted_K_max:.3f} N/m"
    )
    assert loop.measured_K_max == pytest.approx(plain.measured_K_max, rel=0.01)
    assert loop.ratio == pytest.approx(1.0, abs=0.01)
