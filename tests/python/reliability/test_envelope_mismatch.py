"""A safe-gains envelope is tied to one device the way a rig identifies itself: by
the serial the device reports (a simulated device's ``SIM-...`` serial names its
plant: another m, b, c, Δ, T, t_d or force limit is another device) and by the
model the user identified (its hash, and the model file's). Gains proven stable
for one plant say nothing about another (the stability limit of Eq. 22 scales
with m/T² and b/T), so an envelope for another unit is refused before the first
tick; the device is never asked for its model (a rig has none)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from hapticrig.cli import main
from hapticrig.device import open_device
from hapticrig.envelope import (
    EnvelopeError,
    check_device,
    check_gains,
    load_envelope,
    model_file_hash,
    model_hash,
)

ROOT = Path(__file__).resolve().parents[3]
PHANTOM_FILE = ROOT / "calibration/phantom/model.json"
PHANTOM = json.loads(PHANTOM_FILE.read_text())


def _serial(uri: str) -> str:
    dev = open_device(uri)
    try:
        return dev.info().serial
    finally:
        dev.shutdown()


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


def _run(device: str, gains: Path) -> list[str]:
    return ["run", "--device", device, "--K", "100", "--B", "0.2", "--f0", "50", "--n", "1"] + [
        "--duration",
        "0.05",
        "--gains",
        str(gains),
    ]


def test_envelope_for_the_connected_unit_runs(tmp_path: Path, capsys) -> None:
    serial = _serial("sim://phantom")
    assert serial.startswith("SIM-") and serial == _serial("sim://phantom")  # stable
    assert main(_run("sim://phantom", _envelope(tmp_path, device_serial=serial))) == 0


def test_envelope_for_another_plant_is_refused_naming_both_serials(tmp_path: Path, capsys) -> None:
    """The phantom with 5 ms more delay is another plant, so another serial."""
    serial = _serial("sim://phantom")
    other = _serial("sim://phantom?td=0.005")
    assert other != serial
    assert main(_run("sim://phantom?td=0.005", _envelope(tmp_path, device_serial=serial))) == 2
    err = capsys.readouterr().err
    assert "gains.json" in err
    assert f"the envelope is for the device with serial '{serial}'" in err
    assert f"(serial '{other}')" in err


def test_envelope_for_another_serial_is_refused(tmp_path: Path, capsys) -> None:
    envelope = _envelope(tmp_path, device_serial="RIG-0042")
    assert main(_run("sim://phantom", envelope)) == 2
    assert "serial 'RIG-0042', not the connected" in capsys.readouterr().err


def test_serial_check_accepts_the_named_device_only(tmp_path: Path) -> None:
    env = load_envelope(_envelope(tmp_path, device_serial="RIG-0042"))
    ok = check_gains(env, 100.0, 0.2, 50.0, 1, device_serial="RIG-0042")
    assert ok.inside, ok.violations
    other = check_gains(env, 100.0, 0.2, 50.0, 1, device_serial="RIG-0043")
    assert not other.inside
    assert "serial 'RIG-0042'" in other.violations[0] and "'RIG-0043'" in other.violations[0]


def test_a_model_named_for_the_run_must_be_the_envelopes(tmp_path: Path) -> None:
    """The model the user names (e.g. #model=FILE) must hash like the envelope's; a
    recorded model file must be byte for byte the one the envelope was built from."""
    recorded = {"path": str(PHANTOM_FILE), "hash": model_file_hash(PHANTOM_FILE)}
    env = load_envelope(_envelope(tmp_path, model_file=recorded))
    rig = {"uri": "hid://1209:4852/EMU0001", "serial": "EMU0001"}
    assert check_device(env, rig, model=PHANTOM_FILE) == []
    other = dict(PHANTOM, td_s=0.005)
    (why,) = check_device(env, rig, model=other)
    assert "td_s 0 vs 0.005 (envelope vs device)" in why
    edited = tmp_path / "model.json"
    edited.write_text(json.dumps(other))
    (why,) = check_device(env, rig, model=edited)
    assert "is another file or was re-identified: export the gains again" in why


def test_non_string_serial_in_the_file_is_rejected(tmp_path: Path) -> None:
    with pytest.raises(EnvelopeError, match=r"gains.json: 'device_serial' must be a string"):
        load_envelope(_envelope(tmp_path, device_serial=42))
