"""Plant elements from Python: DeviceModel keys and sim:// keys (issue 14).

The physics is checked in tests/cpp/plant/plant_elements_test.cc; here the
Python surface: the model carries the elements, the simulator obeys them.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import hapticrig as hr
from hapticrig.control import SpringDamperLaw
from hapticrig.sim import simulate


def test_rigid_model_has_no_elements_and_writes_no_element_keys() -> None:
    ph = hr.load_model("phantom")
    assert not ph.has_elements
    assert (ph.mode_f_hz, ph.amp_bw_hz, ph.c_static, ph.enc_jitter_counts) == (0.0, 0.0, None, 0.0)
    keys = set(ph.to_dict())
    assert not keys & {"mode_f_hz", "mode_zeta", "mode_mass_ratio", "amp_bw_hz", "c_static_N"}


def test_element_keys_round_trip_through_the_model_file(tmp_path) -> None:
    m = hr.DeviceModel(
        m=0.094,
        b=0.1,
        c=0.11,
        delta=52.5e-6,
        T=1e-3,
        mode_f_hz=85.0,
        mode_zeta=0.04,
        mode_mass_ratio=0.3,
        amp_bw_hz=400.0,
        c_static=0.15,
        enc_jitter_counts=0.2,
    )
    path = tmp_path / "model.json"
    m.save(str(path))
    back = hr.DeviceModel.load(str(path))
    assert back.has_elements
    got = (back.mode_f_hz, back.mode_zeta, back.mode_mass_ratio, back.amp_bw_hz)
    assert got == (85.0, 0.04, 0.3, 400.0)
    assert (back.c_static, back.enc_jitter_counts) == (0.15, 0.2)


def test_bad_element_names_the_value_and_the_fix() -> None:
    with pytest.raises(ValueError) as err:
        hr.DeviceModel(m=0.094, b=0.1, c=0.11, delta=0.0, T=1e-3, c_static=0.05)
    assert str(err.value) == (
        "c_static (breakaway friction) must be finite and >= the Coulomb friction c = 0.11 N, "
        "got 0.05 N; set c_static >= c or omit it (c_static = c)"
    )


def test_stiction_key_holds_a_push_between_c_and_c_static() -> None:
    # F_ext = 0.15 N on the Phantom (c = 0.11 N): it slides away without
    # stiction, and with c_static = 0.2 N it does not move at all.
    law = SpringDamperLaw(K=0.0)
    rigid = simulate("sim://phantom?F_ext=0.15", law, 0.5)
    held = simulate("sim://phantom?F_ext=0.15&c_static=0.2", law, 0.5)
    assert rigid.x[-1] > 1e-3
    np.testing.assert_array_equal(held.x, 0.0)


def test_mode_key_rings_the_motor_side_at_the_mode() -> None:
    # A spring law on the 80 Hz mode device: the motor-side trajectory carries
    # the mode; removing the rigid-body part leaves an 80 Hz component, seen
    # as the (Hann-windowed) spectral peak of x minus the rigid device's x
    # (c = 0, delta = 0; K = 100 N/m shifts the mode by well under 1 Hz).
    law = SpringDamperLaw(K=100.0)
    uri = "sim://phantom?c=0&delta=0&b=0"
    rigid = simulate(uri, law, 2.0, impulse_Ns=0.0094)
    mode = simulate(
        uri + "&mode_f_hz=80&mode_zeta=0.01&mode_mass_ratio=0.3", law, 2.0, impulse_Ns=0.0094
    )
    diff = mode.x - rigid.x
    assert np.max(np.abs(diff)) > 1e-6
    spectrum = np.abs(np.fft.rfft((diff - diff.mean()) * np.hanning(diff.size)))
    freqs = np.fft.rfftfreq(diff.size, 1e-3)
    high = freqs > 50.0  # well above the spring's sqrt(K/m)/2π = 5.2 Hz
    assert math.isclose(freqs[high][np.argmax(spectrum[high])], 80.0, abs_tol=1.0)


def test_jitter_key_flickers_the_reading_not_the_position() -> None:
    # At rest (friction holds it), a 0.5-count jitter makes x_hat flicker
    # around x; the same seed repeats the sequence, another seed does not.
    law = SpringDamperLaw(K=0.0)
    a = simulate("sim://phantom?enc_jitter_counts=0.5&seed=1", law, 1.0)
    b = simulate("sim://phantom?enc_jitter_counts=0.5&seed=1", law, 1.0)
    c = simulate("sim://phantom?enc_jitter_counts=0.5&seed=2", law, 1.0)
    np.testing.assert_array_equal(a.x, 0.0)
    assert np.unique(a.x_hat).size >= 2
    np.testing.assert_array_equal(a.x_hat, b.x_hat)
    assert not np.array_equal(a.x_hat, c.x_hat)
    # At x = 0 with kappa = 0.5 the reading is count 0 while |noise| < 0.5:
    # probability erf(0.5/(0.5 sqrt 2)) = 0.683 for sigma = 0.5 counts.
    frac = np.mean(a.x_hat == 0.0)
    assert abs(frac - math.erf(1 / math.sqrt(2))) < 4 * math.sqrt(0.683 * 0.317 / a.x_hat.size)
