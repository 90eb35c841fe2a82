"""The Section VI stability experiment on hid://, end to end, against the emulated rig.

Run by ctest (tests/cpp/experiments/CMakeLists.txt) under umockdev-wrapper:
the unchanged experiment code (``measure_uncoupled_k_max``) drives the C++
real-time loop of ``hapticrig._core`` on ``hid://1209:4852/EMU0001`` through
the real hidapi and the kernel hidraw file interface, which umockdev plays
against the emulated rig (tests/cpp/transport/emulated_hid_rig.h: the
reference firmware logic in lockstep on the simulator's Plant). The rig is put
on the testbed in this process by the small ctypes library
``hr_emulated_rig_c`` (``HAPTICRIG_EMULATED_RIG_LIB``).

Each trial gets a fresh rig at rest (``before_open``) that starts reporting
once the host has configured it (``after_configure``), as an operator would
release the handle between trials. The excitation is the hardware one: the
loop's open-loop force pulse, J = m v0 = 20 mN s as M = ceil(J / (F_max T)) = 3
samples of J / (M T) = 6.67 N within the rig's F_max = 8 N, then the law; the
device clock ticks the loop on each report.

Physics checked: on a frictionless plant, the measured K_max lies within 1 %
of the exact linear boundary (21) (the bisection's bracket is 1 % wide), the
trial at 0.95 of it decays and the one at 1.026 of it grows; the same
experiment on ``sim://`` of the same model, described as the rig describes
itself (its command resolution: the rig's protocol carries the force in
units of 0.001 N, and the simulated device applies whole units of the
resolution it is given, ``force_resolution``), takes the same decisions,
measures the same boundary and logs every trial the same, tick for tick,
except the link's own fields (host time, report sequence, device status,
compute time, checksum); with no person touching, the recorded
malicious-touch run finds no vibration.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

import hapticrig as hr
from hapticrig import logfile
from hapticrig.experiments import (
    Impulse,
    StabilityRampOptions,
    TrialSettings,
    device_model,
    measure_uncoupled_k_max,
    record_malicious_touch,
    run_trial,
    trial_settings,
)
from hapticrig.experiments.trials import spring_damper
from hapticrig.model import calibration_dir

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "transport"))
from emulated_rig_ctypes import EmulatedRig as RigPerTrial  # noqa: E402

NO_SAMPLE = 0b11  # log flags of a tick without a fresh sample

URI = "hid://1209:4852/EMU0001"
# The rig: 40000 counts/m (Δ = 25 µm), 1 kHz reports, 8 N actuator.
MODEL = {
    "schema": "hapticrig.device_model/1",
    "name": "emulated-rig",
    "description": "plant behind the emulated hidraw rig (tests/cpp/experiments)",
    "m_kg": 0.1,
    "b_Ns_per_m": 0.1,
    "c_N": 0.0,
    "delta_m": 2.5e-5,
    "T_s": 0.001,
    "td_s": 0.002,
    "max_force_N": 8.0,
}
B, F0, N = 0.5, 50.0, 1
V0 = 0.2  # impulse 20 mN s: 3 samples of 6.67 N within the rig's 8 N


def rig_settings(r: RigPerTrial, log_dir: Path) -> TrialSettings:
    """Trials on the emulated rig: a fresh rig per trial, device clock, logged."""

    def lenient(options) -> None:
        # Host stalls on this shared machine can last 100s of ms: a lenient watchdog.
        options.watchdog_s = 5.0

    return TrialSettings(
        clock="device",
        loop=lenient,
        before_open=r.before_open,
        after_configure=r.after_configure,
        log_dir=str(log_dir),
    )


@pytest.fixture()
def rig(tmp_path):
    path = tmp_path / "emulated-rig.json"
    path.write_text(json.dumps(MODEL))
    r = RigPerTrial(str(path))
    with trial_settings(rig_settings(r, tmp_path / "logs")):
        yield r, str(path), tmp_path / "logs"
    r.close()


@pytest.fixture(params=["phantom", "example"])
def model_rig(request, tmp_path):
    # The emulated rig with a shipped model's plant behind it: the Phantom
    # (Coulomb friction 0.11 N, Δ = 52.5 µm, which float32 counts/m cannot carry)
    # and the paper's example display (0.1 N friction, 3 ms delay, Δ = 50 µm).
    path = calibration_dir() / request.param / "model.json"
    r = RigPerTrial(str(path))
    with trial_settings(rig_settings(r, tmp_path / "logs")):
        yield r, str(path), tmp_path / "logs"
    r.close()


def test_stability_ramp_on_hid_finds_the_linear_boundary(rig) -> None:
    r, model_path, logs = rig
    options = StabilityRampOptions(
        impulse_velocity_m_s=V0, rel_tol=0.01, ramp_factor=1.08, start_fraction=0.95
    )
    hid = measure_uncoupled_k_max(f"{URI}#model={model_path}", B, F0, N, options)
    hid_logs = sorted(logs.glob("*.hrlog"))
    sim_dir = logs.parent / "sim-logs"
    with trial_settings(sim_settings(sim_dir)):
        sim = measure_uncoupled_k_max(sim_like_the_rig(model_path, r), B, F0, N, options)
    print(
        f"\nhid:// K_max {hid.measured_K_max:.3f} N/m (bracket {hid.bracket[0]:.3f}.."
        f"{hid.bracket[1]:.3f}, {len(hid.trials)} trials, {sum(r.ticks)} rig ticks); "
        f"sim:// {sim.measured_K_max:.3f}; Inequality (21) {hid.predicted_K_max:.3f}; "
        f"ratio {hid.ratio:.4f}"
    )
    for t in hid.trials:
        print(f"  K = {t.K_N_per_m:9.3f} N/m  grows {t.growing!s:5s} g {t.growth_per_window:.5f}")
    # every trial really went through hidapi to the emulated rig
    assert len(r.descriptions) == len(hid.trials)
    assert all(d["kind"] == "hid" and d["uri"].startswith(URI) for d in r.descriptions)
    assert all(ticks > 1000 for ticks in r.ticks)
    # ... excited by the open-loop pulse the loop commanded before the law
    headers = [logfile.read_header(p) for p in hid_logs]
    assert len(headers) == len(hid.trials)
    for h in headers:
        assert h["device"]["kind"] == "hid"
        assert h["excitation"]["pulse_ticks"] == 3
        assert h["excitation"]["pulse_force_N"] == pytest.approx(0.02 / 3e-3, rel=1e-12)
        assert h["summary"]["reason"] == "completed"
    # 0.95 K_max decays, 0.95 * 1.08 = 1.026 K_max grows: the pair around (21)
    first, second = hid.trials[0], hid.trials[1]
    assert first.K_N_per_m < hid.predicted_K_max < second.K_N_per_m
    assert (first.growing, second.growing) == (False, True)
    assert hid.ratio == pytest.approx(1.0, abs=0.01)
    # the same experiment on sim:// (lockstep clock, same loop, pulse and safety monitor)
    assert [t.K_N_per_m for t in hid.trials] == [t.K_N_per_m for t in sim.trials]
    assert [t.growing for t in hid.trials] == [t.growing for t in sim.trials]
    assert hid.measured_K_max == sim.measured_K_max
    # ... and logs every trial the same, tick for tick (the link's fields aside)
    sim_logs = sorted(sim_dir.glob("*.hrlog"))
    assert len(sim_logs) == len(hid_logs) == len(hid.trials)
    gaps = [assert_same_log(a, b) for a, b in zip(hid_logs, sim_logs, strict=True)]
    print(
        f"  {len(hid_logs)} trial logs equal tick for tick; hid:// ticks without a report: {gaps}"
    )


def test_stability_ramp_on_sim_model_and_on_the_rig_with_its_plant_agree(model_rig) -> None:
    # A shipped model's plant behind the emulated hidraw rig, against sim://MODEL
    # with the rig's command unit and force limit as URI keys: the same ramp, the
    # same decisions, the same boundary and the same logs tick for tick. The
    # DESCRIPTION's integer picometres per count carry Δ exactly (52.5 µm is not
    # a float32 number of counts per metre).
    r, model_path, logs = model_rig
    model = hr.load_model(model_path)
    options = StabilityRampOptions(
        impulse_velocity_m_s=V0, rel_tol=0.02, ramp_factor=1.1, start_fraction=0.9
    )
    hid = measure_uncoupled_k_max(f"{URI}#model={model_path}", B, F0, N, options)
    assert r.descriptions[0]["delta_m"] == model.delta  # the model's Δ, bit for bit
    sim_dir = logs.parent / "sim-logs"
    with trial_settings(sim_settings(sim_dir)):
        sim = measure_uncoupled_k_max(sim_like_the_rig(model.name, r), B, F0, N, options)
    print(
        f"\n{model.name} plant: hid:// K_max {hid.measured_K_max:.3f} N/m "
        f"({len(hid.trials)} trials), sim://{model.name} {sim.measured_K_max:.3f}, "
        f"Inequality (21) {hid.predicted_K_max:.3f}"
    )
    assert all(d["kind"] == "hid" for d in r.descriptions) and len(r.descriptions) == len(
        hid.trials
    )
    assert [t.K_N_per_m for t in hid.trials] == [t.K_N_per_m for t in sim.trials]
    assert [t.growing for t in hid.trials] == [t.growing for t in sim.trials]
    assert any(t.growing for t in hid.trials) and not all(t.growing for t in hid.trials)
    assert hid.measured_K_max == sim.measured_K_max
    hid_logs, sim_logs = sorted(logs.glob("*.hrlog")), sorted(sim_dir.glob("*.hrlog"))
    assert len(hid_logs) == len(sim_logs) == len(hid.trials)
    for a, b in zip(hid_logs, sim_logs, strict=True):
        assert_same_log(a, b)
        # the handle moved by many counts, so x̂ = counts Δ was exercised
        assert np.abs(logfile.load(b).records["x_hat_m"]).max() > 20 * model.delta


def test_devices_lists_the_rig_with_the_resolutions_it_describes(model_rig, capsys) -> None:
    # `hapticrig devices` on the emulated rig: the DESCRIPTION's exact Δ (the model's)
    # and command unit, as text and as JSON.
    from hapticrig.cli import main

    r, model_path, _ = model_rig
    model = hr.load_model(model_path)
    r.create()
    assert main(["devices"]) == 0
    out = capsys.readouterr().out
    assert out.startswith(URI) and f"(delta = {model.delta:.6g} m)" in out
    assert "max force 8 N in units of 0.001 N, period 1 ms" in out
    assert main(["devices", "--json"]) == 0
    (listed,) = json.loads(capsys.readouterr().out)["rigs"]
    assert listed["delta_m"] == model.delta and listed["force_resolution_N"] == 0.001
    assert listed["uri"] == URI and listed["error"] == ""


def sim_settings(log_dir: Path) -> TrialSettings:
    """The same trials on sim:// (lockstep clock, the same loop, pulse and safety), logged."""
    return TrialSettings(loop=lambda o: setattr(o, "watchdog_s", 5.0), log_dir=str(log_dir))


# The link's own fields: when the host and the device saw the tick, the report
# sequence number and the rig's status bits, the tick's compute time and the
# record's checksum (which covers them). Everything else is the loop's physics.
LINK_FIELDS = {"host_time_ns", "sequence", "device_status", "compute_ns", "checksum"}


def sim_like_the_rig(model: str, rig: RigPerTrial) -> str:
    """sim:// of the rig's model, with the command unit and force limit the rig described.

    The rig's DESCRIPTION carries its encoder step and force unit exactly (integer
    picometres per count, nanonewtons per unit), so the host's Δ and unit are the
    doubles nearest 52.5 µm and 1 mN, as in the model file and in this URI; the
    simulated device applies whole units of ``force_resolution`` up to
    ``max_force``, so the plant behind both sees the same force. ``repr`` keeps
    the doubles exact.
    """
    d = rig.descriptions[0]
    assert d["force_resolution_N"] == 0.001  # exactly: the rig's unit in nN
    return (
        f"sim://{model}?force_resolution={d['force_resolution_N']!r}&max_force={d['max_force_N']!r}"
    )


def assert_same_log(hid_path, sim_path) -> int:
    """Every fresh hid:// record equals the sim:// one, field by field, but LINK_FIELDS.

    Returns the hid:// ticks without a fresh report (device-clock read timeouts:
    the link's timing, not the loop's physics). Floats compare exactly (NaN = NaN).
    """
    hid, sim = logfile.load(hid_path), logfile.load(sim_path)
    assert hid.header["device"]["kind"] == "hid" and sim.header["device"]["kind"] == "sim"
    assert hid.header["device"]["force_resolution_N"] == sim.header["device"]["force_resolution_N"]
    assert hid.header["excitation"] == sim.header["excitation"]
    assert hid.header["law"] == sim.header["law"]
    a = hid.records[(hid.records["flags"] & NO_SAMPLE) == 0]
    b = sim.records
    assert a.dtype == b.dtype and a.size == b.size, (hid_path.name, a.size, b.size)
    for name in a.dtype.names:
        if name in LINK_FIELDS:
            continue
        x, y = a[name], b[name]
        same = (x == y) | (np.isnan(x) & np.isnan(y)) if x.dtype.kind == "f" else x == y
        assert np.all(same), f"{hid_path.name}: {name} differs first at tick {int(np.argmin(same))}"
    return int(hid.records.size - a.size)


def test_one_trial_logs_the_same_record_on_hid_and_on_sim_tick_for_tick(rig, tmp_path) -> None:
    # One trial at 0.9 of the boundary (21) = 230.75 N/m for 1.5 s, the same law
    # object type on both. The sim:// device applies the rig's command resolution
    # (sim_like_the_rig), as the rig's link does: every fresh record is the same, tick
    # for tick, except the link's own fields, velocity estimate and device time included.
    r, model_path, logs = rig
    model = device_model(f"sim://{model_path}")
    trial = dict(duration_s=1.5, excitation=Impulse(0.02))
    run_trial(f"{URI}#model={model_path}", spring_damper(model, *law_args()), **trial)
    sim_logs = tmp_path / "sim-logs"
    with trial_settings(TrialSettings(log_dir=str(sim_logs))):
        run_trial(sim_like_the_rig(model_path, r), spring_damper(model, *law_args()), **trial)
    (hid_path,) = sorted(logs.glob("*.hrlog"))
    (sim_path,) = sorted(sim_logs.glob("*.hrlog"))
    gaps = assert_same_log(hid_path, sim_path)
    print(f"\n{gaps} hid:// ticks without a fresh report")
    sim = logfile.load(sim_path)
    assert sim.records.size == 1500
    # the pulse (3 samples of 6.67 N) then the law's force, applied in whole 1 mN units
    assert sim.header["excitation"]["pulse_ticks"] == 3
    # and the trial really moved: the pulse, then a decaying ring of several mm
    assert np.abs(sim.records["x_hat_m"]).max() > 1e-3


def test_sim_force_resolution_is_validated_and_described() -> None:
    # The simulated device applies whole units of its command resolution; a bad one
    # is refused naming the key and the fix.
    law = hr.SpringDamperLaw(K=100.0, B=0.0, f0=0.0, n=0, k=0, T=1e-3)
    opts = hr.LoopOptions(rate_hz=1000.0, duration_s=0.05)
    run = hr.run_law("sim://phantom?force_resolution=0.001&x0=0.0123456", law, opts)
    assert run.device["force_resolution_N"] == 0.001
    with pytest.raises(ValueError, match=r"force_resolution must be finite and >= 0 N.*got -1"):
        hr.run_law("sim://phantom?force_resolution=-1", law, opts)


def law_args() -> tuple[float, float, float, int]:
    return 0.9 * 230.75, B, F0, N


def test_validate_cli_on_hid_prints_measured_against_predicted(rig, capsys) -> None:
    from hapticrig.cli import main

    r, model_path, _ = rig
    argv = ["validate", "--device", URI, "--model", model_path, "--experiment", "stability"]
    argv += ["--B", str(B), "--f0", str(F0), "--n", str(N), "--v0", str(V0)]
    argv += ["--rel-tol", "0.01", "--json"]
    assert main(argv) == 0
    d = json.loads(capsys.readouterr().out)
    print(f"\nhapticrig validate on hid://: {json.dumps(d)}")
    assert d["device"] == f"{URI}#model={model_path}"
    assert d["predicted_K_max"] == pytest.approx(230.75, rel=1e-3)
    assert d["ratio"] == pytest.approx(1.0, abs=0.01)
    assert d["impulse_velocity_m_s"] == V0
    assert len(r.descriptions) == d["trials"]


def test_recorded_touch_on_hid_runs_the_vibration_detector(rig) -> None:
    r, model_path, _ = rig
    # Nobody touches the emulated handle: at rest on a boundary-free reading
    # there is no vibration, whatever K is relative to the onset (52).
    res = record_malicious_touch(
        f"{URI}#model={model_path}", 300.0, B, F0, N, duration_s=2.0, keep_record=True
    )
    assert r.descriptions and r.descriptions[-1]["kind"] == "hid"
    assert res.limit_cycle is False
    assert res.t is not None and res.t.size >= 1900
    assert res.user == "recorded touch, 2 s"
