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
"""

from __future__ import annotations

import ctypes
import json
import os

import pytest

from hapticrig.experiments import StabilityRampOptions, measure_uncoupled_k_max
from hapticrig.experiments.trials import TrialSettings, trial_settings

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


class AvrRig:
    """The firmware on simavr behind the emulated node (ctypes over hr_emulated_avr_rig_c)."""

    def __init__(self, model_path: str, create: str = "hr_emu_rig_create") -> None:
        lib = ctypes.CDLL(os.environ["HAPTICRIG_EMULATED_RIG_LIB"])
        for name in ("hr_emu_rig_create", "hr_emu_rig_create_answering"):
            f = getattr(lib, name)
            f.restype = ctypes.c_void_p
            f.argtypes = [ctypes.c_char_p, ctypes.c_double, ctypes.c_char_p, ctypes.c_size_t]
        for name in ("hr_emu_rig_start", "hr_emu_rig_destroy"):
            getattr(lib, name).argtypes = [ctypes.c_void_p]
        lib.hr_emu_rig_ticks.argtypes = [ctypes.c_void_p]
        lib.hr_emu_rig_ticks.restype = ctypes.c_uint
        d = ctypes.POINTER(ctypes.c_double)
        lib.hr_emu_rig_cycles.argtypes = [ctypes.c_void_p, d, d, d]
        self._lib = lib
        self._model = model_path.encode()
        self._create = getattr(lib, create)
        self._rig: int | None = None
        self.descriptions: list[dict] = []
        self.ticks: list[int] = []
        self.cycles: list[tuple[float, float, float]] = []

    def before_open(self) -> None:
        self.close()
        error = ctypes.create_string_buffer(512)
        rig = self._create(self._model, 0.0, error, len(error))
        if not rig:
            raise RuntimeError(f"AVR rig: {error.value.decode()}")
        self._rig = rig

    def after_configure(self, description: dict) -> None:
        self.descriptions.append(description)
        self._lib.hr_emu_rig_start(self._rig)

    def close(self) -> None:
        if self._rig is not None:
            self.ticks.append(int(self._lib.hr_emu_rig_ticks(self._rig)))
            mean, peak, busy = ctypes.c_double(), ctypes.c_double(), ctypes.c_double()
            self._lib.hr_emu_rig_cycles(self._rig, mean, peak, busy)
            self.cycles.append((mean.value, peak.value, busy.value))
            self._lib.hr_emu_rig_destroy(self._rig)
            self._rig = None


def write_model(tmp_path, **changes) -> str:
    path = tmp_path / f"avr-rig{len(list(tmp_path.glob('avr-rig*.json')))}.json"
    path.write_text(json.dumps({**MODEL, **changes}))
    return str(path)


@pytest.fixture()
def rig(tmp_path):
    model_path = write_model(tmp_path)
    r = AvrRig(model_path)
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
