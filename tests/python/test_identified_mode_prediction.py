"""Identification and analysis joined on a device with a structural mode (issue #14).

Physics: a Phantom-like joint with a structural mode between motor and handle and no
Coulomb friction. ``hapticrig identify`` must keep the mode (and nothing else), and
the uncoupled stability limit (21) predicted from the *identified* model must be
within 2 % of the boundary the stability ramp measures on the simulator at four
(B, f0, n) settings, where the rigid part of the same identified model misses by
more. Run with -s to see the table.
"""

from __future__ import annotations

import json

import pytest

import hapticrig as hr
from hapticrig.analysis import uncoupled_k_max
from hapticrig.cli import main
from hapticrig.experiments import measure_uncoupled_k_max

SETTINGS = [(2.0, 50.0, 2), (5.0, 30.0, 2), (1.0, 200.0, 3), (0.5, 100.0, 1)]
# Ceres fits on the host dominate: left out of the sanitizer run (.ci/sanitize).
pytestmark = pytest.mark.host_fit


@pytest.mark.parametrize(
    "keys", ["mode_f_hz=100&mode_zeta=0.04&mode_mass_ratio=0.4&c=0"], ids=["100Hz"]
)
def test_the_identified_mode_predicts_the_measured_boundary_within_2_percent(
    keys: str, tmp_path, capsys
) -> None:
    device = f"sim://phantom?{keys}"
    out = tmp_path / "dev" / "model.json"
    argv = ["identify", "--device", device, "--trials", "3", "--duration", "6"]
    argv += ["--objective", "l2", "--out", str(out), "--json"]
    assert main(argv) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["structure"] == ["mode"]
    model = hr.DeviceModel.load(str(out))
    rigid = hr.DeviceModel(
        m=model.m, b=model.b, c=model.c, delta=model.delta, T=model.T, td=model.td
    )
    rows = []
    for B, f0, n in SETTINGS:
        measured = measure_uncoupled_k_max(device, B, f0, n).measured_K_max
        rows.append(
            (B, f0, n, measured, uncoupled_k_max(model, B, f0, n), uncoupled_k_max(rigid, B, f0, n))
        )
    with capsys.disabled():
        print(
            f"\n{device}: identified mode {model.mode_f_hz:.2f} Hz, zeta {model.mode_zeta:.4f}, "
            f"ratio {model.mode_mass_ratio:.4f}"
        )
        for B, f0, n, meas, ki, kr in rows:
            print(
                f"  B {B:4.1f} f0 {f0:5.0f} n {n}: measured {meas:8.2f}, identified model "
                f"{ki:8.2f} ({100 * (ki / meas - 1):+.3f} %), its rigid part {kr:8.2f} "
                f"({100 * (kr / meas - 1):+.2f} %)"
            )
    for B, f0, n, meas, ki, kr in rows:
        assert ki == pytest.approx(meas, rel=0.02), (B, f0, n)
        assert abs(kr / meas - 1) > abs(ki / meas - 1), (B, f0, n)
