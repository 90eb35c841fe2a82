"""hid:// end to end through the compiled ATmega32u4 firmware on simavr.

Run by ctest (tests/cpp/firmware_avr/CMakeLists.txt) under umockdev-wrapper.
The host side is unchanged: hidapi, the ``hid://`` transport, the C++
real-time loop of ``hapticrig._core`` and the Python experiment and
identification code. Behind ``/dev/hidraw0`` (umockdev) the rig is the
firmware ELF running on simavr's ATmega32u4 at 16 MHz, its USB controller
played by the harness, and the plant of the model below at its pins (PWM duty
and direction -> force, quadrature edges from the simulated position); the
ctypes library ``hr_emulated_avr_rig_c`` (``HAPTICRIG_EMULATED_RIG_LIB``) puts
it on the testbed, with the C interface of tests/cpp/experiments.

What the firmware adds to the sim:// device of the same model: the force is
quantized to the PWM step (8 N / 799 = 10 mN), and a command takes effect when
the MCU has decoded it (~0.4 ms after it arrives) instead of at the sample
boundary, so the loop delay grows by under a sample. The measured stability
boundary therefore lies between the sim:// boundary of the model and that of
the model with td increased by one sample T (more delay lowers it).

``hapticrig identify`` runs all its trials and rests in one session of the
rig (opened once, the rig created before and started after the host configured
it through the same ``trial_settings`` hooks as the validation): on a plant
with friction, the l2 fit with the delay estimated finds m and b within 1 and
3 % and c within 10 % of the plant's, and a delay between the plant's t_d and
t_d + T (the firmware's under-a-sample delay is part of the device it
identifies).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

from hapticrig.experiments import StabilityRampOptions, measure_uncoupled_k_max
from hapticrig.experiments.trials import TrialSettings, trial_settings

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "transport"))
from emulated_rig_ctypes import EmulatedRig  # noqa: E402

URI = "hid://1209:4852/EMU0001"
MODEL = {
    "schema": "hapticrig.device_model/1",
    "name": "avr-rig",
    "description": "plant at the pins of the simulated ATmega32u4 rig (tests/cpp/firmware_avr)",
    "m_kg": 0.1,
    "b_Ns_per_m": 0.1,
    "c_N": 0.0,
    "delta_m": 2.5e-5,
    "T_s": 0.001,
    "td_s": 0.002,
    "max_force_N": 8.0,
}
B, F0, N = 0.5, 50.0, 1
V0 = 0.2


def write_model(tmp_path, **changes) -> str:
    path = tmp_path / f"avr-rig{len(list(tmp_path.glob('avr-rig*.json')))}.json"
    path.write_text(json.dumps({**MODEL, **changes}))
    return str(path)


@pytest.fixture()
def rig(tmp_path):
    model_path = write_model(tmp_path)
    r = EmulatedRig(model_path)
    settings = TrialSettings(
        clock="device",
        loop=lambda o: setattr(o, "watchdog_s", 5.0),
        before_open=r.before_open,
        after_configure=r.after_configure,
        log_dir=str(tmp_path / "logs"),
    )
    with trial_settings(settings):
        yield r, model_path, tmp_path
    r.close()


def test_validate_stability_on_hid_through_the_firmware_lies_within_its_added_delay(
    rig, capsys
) -> None:
    from hapticrig.cli import main

    r, model_path, tmp_path = rig
    argv = ["validate", "--device", URI, "--model", model_path, "--experiment", "stability"]
    argv += ["--B", str(B), "--f0", str(F0), "--n", str(N), "--v0", str(V0)]
    argv += ["--rel-tol", "0.02", "--json"]
    assert main(argv) == 0
    d = json.loads(capsys.readouterr().out)
    options = StabilityRampOptions(
        impulse_velocity_m_s=V0, rel_tol=0.02, ramp_factor=1.08, start_fraction=0.95
    )
    with trial_settings(TrialSettings()):
        sim = measure_uncoupled_k_max(f"sim://{model_path}", B, F0, N, options)
        later = write_model(tmp_path, td_s=MODEL["td_s"] + MODEL["T_s"])
        sim_late = measure_uncoupled_k_max(f"sim://{later}", B, F0, N, options)
    mean, peak, busy = max(r.cycles, key=lambda c: c[1]) if r.cycles else (0.0, 0.0, 0.0)
    print(
        f"\nhapticrig validate on hid:// (ATmega32u4 firmware): {json.dumps(d)}\n"
        f"sim:// K_max {sim.measured_K_max:.2f} N/m (td {MODEL['td_s'] * 1e3:.0f} ms), "
        f"{sim_late.measured_K_max:.2f} (td + T); {sum(r.ticks)} rig ticks; simulated MCU: tick "
        f"{mean:.0f} cycles mean, {peak:.0f} max of 16000, busy {100 * busy:.1f} %"
    )
    assert d["device"] == f"{URI}#model={model_path}"
    assert d["predicted_K_max"] == pytest.approx(230.75, rel=1e-3)
    assert len(r.descriptions) == d["trials"]
    assert all(desc["kind"] == "hid" and desc["uri"].startswith(URI) for desc in r.descriptions)
    # the firmware's delay can only lower the boundary, by less than one more sample
    measured = d["measured_K_max"]
    assert sim_late.measured_K_max * 0.98 <= measured <= sim.measured_K_max * 1.02


# The plant identified through the firmware: the model above with friction.
ID_PLANT = {"b_Ns_per_m": 0.5, "c_N": 0.02}


def test_identify_on_hid_through_the_firmware_finds_the_plants_m_b_c(tmp_path, capsys) -> None:
    from hapticrig.cli import main

    model_path = write_model(tmp_path, **ID_PLANT)
    r = EmulatedRig(model_path)
    out = tmp_path / "avr-identified" / "model.json"
    argv = ["identify", "--device", URI, "--trials", "2", "--duration", "3", "--rest", "0.2"]
    argv += ["--objective", "l2", "--estimate-delay", "--clock", "device", "--watchdog", "5"]
    # The low band only: under the default 2 N, 20-250 Hz high-band chirp the firmware's
    # command latency (0.73 ms, not a whole number of ticks, on top of the plant's 2 ms)
    # biases b by -4 % (rigid fit) to -6 % (structure auto), measured through this
    # firmware; this plant has no element the high band would be needed for.
    argv += ["--out", str(out), "--json", "--high-band-amplitude", "0"]
    hooks = TrialSettings(before_open=r.before_open, after_configure=r.after_configure)
    try:
        with trial_settings(hooks):
            assert main(argv) == 0
    finally:
        r.close()
    table = json.loads(capsys.readouterr().out)["l2"]
    model = json.loads(out.read_text())
    mean, peak, busy = r.cycles[0]
    print(
        f"\nhapticrig identify on hid:// (ATmega32u4 firmware), 2 x 3 s chirp, l2, td estimated: "
        f"m {1e3 * model['m_kg']:.2f} g (plant 100), b {model['b_Ns_per_m']:.4f} Ns/m (0.5), "
        f"c {model['c_N']:.4f} N (0.02), td {1e3 * table['td']['mean']:.3f} ms (plant 2); "
        f"{r.ticks[0]} rig ticks, {r.unanswered[0]} end-of-loop commands unanswered; tick "
        f"{mean:.0f} cycles mean, {peak:.0f} max, busy {100 * busy:.1f} %"
    )
    # one session: the host opened and configured the rig once for all trials and rests
    assert len(r.descriptions) == 1 and r.descriptions[0]["kind"] == "hid"
    assert r.ticks[0] >= 2 * 3000 + 200
    assert model["m_kg"] == pytest.approx(0.1, rel=0.01)
    assert model["b_Ns_per_m"] == pytest.approx(0.5, rel=0.03)
    assert model["c_N"] == pytest.approx(0.02, rel=0.10)
    assert model["delta_m"] == pytest.approx(2.5e-5) and model["T_s"] == pytest.approx(1e-3)
    # the firmware adds under one sample of delay to the plant's 2 ms
    assert 0.002 <= table["td"]["mean"] <= 0.003
