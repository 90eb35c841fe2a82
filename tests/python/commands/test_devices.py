"""``hapticrig devices`` on a machine with no rig attached (the emulated-rig
listing is tested in C++ under umockdev: tests/cpp/transport/hid_emulated_session.cc)."""

from __future__ import annotations

import json

import pytest

from hapticrig.cli import main
from hapticrig.commands.devices import AttachedRig, attached_rigs


def test_devices_prints_each_rig_or_says_none_is_attached(
    capsys: pytest.CaptureFixture[str],
) -> None:
    rigs, _ = attached_rigs()
    assert main(["devices"]) == 0
    out = capsys.readouterr().out
    if not rigs:
        assert "no rig attached (looked for hid://1209:4852 and usb://1209:4853)" in out
        assert "sim://MODEL is always available" in out
    for rig in rigs:
        assert rig.uri in out


def test_json_lists_rigs_and_problems(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["devices", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    rigs, _ = attached_rigs()
    assert [r["uri"] for r in data["rigs"]] == [r.uri for r in rigs]
    assert isinstance(data["problems"], list)
    assert all(isinstance(p, str) and p for p in data["problems"])


def test_attached_rig_fields_match_the_binding() -> None:
    fields = set(AttachedRig.__dataclass_fields__)
    assert fields == {
        "uri",
        "kind",
        "name",
        "serial",
        "firmware_version",
        "delta_m",
        "counts_per_m",
        "max_force_N",
        "force_resolution_N",
        "period_s",
        "path",
        "error",
    }
