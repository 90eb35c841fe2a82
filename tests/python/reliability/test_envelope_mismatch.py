"""A safe-gains envelope is tied to one device: its model hash (the SHA-256 of the
physical parameters m, b, c, Δ, T, t_d, max force) and, when it names one, the
device serial. Gains proven stable for one plant say nothing about another (the
stability limit of Eq. 22 scales with m/T² and b/T), so an envelope for another
model or another unit is refused before the first tick."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from hapticrig.envelope import GainsOutsideEnvelope, check_gains, load_envelope, model_hash
from hapticrig.runner import run_spring_damper

ROOT = Path(__file__).resolve().parents[3]
PHANTOM = json.loads((ROOT / "calibration/phantom/model.json").read_text())


def _envelope(tmp_path: Path, **extra: Any) -> Path:
    env = {
        "schema": "hapticrig.gains_envelope/1",
        "device_model": PHANTOM,
        "model_hash": model_hash(PHANTOM),
        "criterion": "uncoupled stability (Eq. 22)",
        "margin": 0.8,
        "regions": [
            {
                "name": "n1",
                "n": 1,
                "f0_Hz": [20.0, 100.0],
                "B_Ns_per_m": [0.0, 1.0],
                "K_N_per_m": [0.0, 300.0],
            }
        ],
        **extra,
    }
    path = tmp_path / "gains.json"
    path.write_text(json.dumps(env))
    return path


def test_envelope_for_the_connected_model_runs(tmp_path: Path) -> None:
    result = run_spring_damper(
        "sim://phantom",
        100.0,
        0.2,
        50.0,
        1,
        duration_s=0.05,
        clock="lockstep",
        gains=_envelope(tmp_path),
    )
    assert result.completed, result.message


def test_envelope_for_another_model_hash_is_refused_naming_the_differing_field(
    tmp_path: Path,
) -> None:
    """The same gains on the phantom with 5 ms more delay: t_d differs, the hash too."""
    with pytest.raises(GainsOutsideEnvelope, match=r"td_s 0 vs 0\.005") as info:
        run_spring_damper(
            "sim://phantom?td=0.005",
            100.0,
            0.2,
            50.0,
            1,
            duration_s=0.05,
            clock="lockstep",
            gains=_envelope(tmp_path),
        )
    assert "gains.json" in str(info.value)
    assert "not the device's model" in str(info.value)


def test_envelope_for_another_serial_is_refused(tmp_path: Path) -> None:
    """The simulated phantom reports no serial, so an envelope bound to unit RIG-0042
    (same model hash) is refused before any force is written."""
    with pytest.raises(GainsOutsideEnvelope, match=r"serial 'RIG-0042', not the connected"):
        run_spring_damper(
            "sim://phantom",
            100.0,
            0.2,
            50.0,
            1,
            duration_s=0.05,
            clock="lockstep",
            gains=_envelope(tmp_path, device_serial="RIG-0042"),
        )


def test_serial_check_accepts_the_named_device_only(tmp_path: Path) -> None:
    env = load_envelope(_envelope(tmp_path, device_serial="RIG-0042"))
    ok = check_gains(env, 100.0, 0.2, 50.0, 1, device_model=PHANTOM, device_serial="RIG-0042")
    assert ok.inside, ok.violations
    other = check_gains(env, 100.0, 0.2, 50.0, 1, device_model=PHANTOM, device_serial="RIG-0043")
    assert not other.inside
    assert "serial 'RIG-0042'" in other.violations[0] and "'RIG-0043'" in other.violations[0]


def test_non_string_serial_in_the_file_is_rejected(tmp_path: Path) -> None:
    from hapticrig.envelope import EnvelopeError

    with pytest.raises(EnvelopeError, match=r"gains.json: 'device_serial' must be a string"):
        load_envelope(_envelope(tmp_path, device_serial=42))
