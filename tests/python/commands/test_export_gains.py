"""``hapticrig export-gains`` and the loop enforcing what it wrote (``hapticrig run --gains``)."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from hapticrig.analysis import uncoupled_k_max
from hapticrig.cli import main
from hapticrig.device import device_model
from hapticrig.envelope import check_gains, load_envelope

DEVICE = "sim://phantom?td=0.005"


@pytest.fixture(scope="module")
def gains(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("gains") / "gains.json"
    assert (
        main(
            [
                "export-gains",
                "--model",
                DEVICE,
                "--region",
                "B1",
                "--orders",
                "2",
                "--out",
                str(path),
            ]
        )
        == 0
    )
    return path


def test_envelope_records_model_limits_margin_provenance_and_recommended_gains(gains) -> None:
    env = load_envelope(gains)
    assert env["margin"] == 0.8
    assert env["provenance"]["region"] == "B1"
    assert env["provenance"]["model_source"] == DEVICE
    assert env["device_model"]["td_s"] == 0.005
    rec = env["recommended"]
    # just under 80 % of the stiffest B1 stiffness (the minimum over its small cell), inside
    assert 0.75 * rec["stiffest_K_N_per_m"] < rec["K_N_per_m"] <= 0.8 * rec["stiffest_K_N_per_m"]
    assert check_gains(env, rec["K_N_per_m"], rec["B_Ns_per_m"], rec["f0_Hz"], rec["n"]).inside
    for r in env["regions"]:
        assert r["K_N_per_m"][1] == pytest.approx(0.8 * r["stability_limit_N_per_m"])


def _run(gains: Path, K: float, rec: dict, *extra: str, device: str = DEVICE) -> int:
    return main(
        [
            "run",
            "--device",
            device,
            "--gains",
            str(gains),
            "--clock",
            "lockstep",
            "--duration",
            "2",
            "--K",
            repr(K),
            "--B",
            repr(rec["B_Ns_per_m"]),
            "--f0",
            repr(rec["f0_Hz"]),
            "--n",
            str(rec["n"]),
            *extra,
        ]
    )


def test_run_accepts_the_exported_gains_and_refuses_1p3x_the_boundary(gains, capsys) -> None:
    rec = load_envelope(gains)["recommended"]
    # the exported gains after an impulse: the loop completes, no brake, no detector stop
    assert _run(gains, rec["K_N_per_m"], rec, device=DEVICE + "&v0=0.3") == 0
    assert "braking 0," in capsys.readouterr().out
    # 1.3 x the predicted uncoupled stability boundary at the same B, f0, n
    k_stab = uncoupled_k_max(device_model(DEVICE), rec["B_Ns_per_m"], rec["f0_Hz"], rec["n"])
    assert _run(gains, 1.3 * k_stab, rec) == 2
    err = capsys.readouterr().err
    assert "gains refused by" in err and "exceeds the envelope's limit" in err
    assert "pass --unsafe to run anyway" in err
    # with --unsafe it runs; after an impulse (v0 = 0.3 m/s) the oscillation grows
    # until the loop's safety interlocks (velocity brake / instability detector) act
    code = _run(gains, 1.3 * k_stab, rec, "--unsafe", device=DEVICE + "&v0=0.3")
    out, err = capsys.readouterr()
    assert "--unsafe: running outside the envelope" in err
    braking = re.search(r"braking (\d+)", out)
    assert code == 1 or (braking and int(braking.group(1)) > 0), out


def test_bad_region_and_margin_name_the_value_and_the_fix(tmp_path, capsys) -> None:
    out = str(tmp_path / "g.json")
    assert main(["export-gains", "--model", "phantom", "--region", "C2", "--out", out]) == 2
    err = capsys.readouterr().err
    assert "--region 'C2' is not exportable; choose one of A1, A2" in err
    assert main(["export-gains", "--model", "phantom", "--margin", "1.5", "--out", out]) == 2
    assert "--margin must be in (0, 1], got 1.5; e.g. --margin 0.8" in capsys.readouterr().err


def test_help_shows_examples(capsys) -> None:
    with pytest.raises(SystemExit):
        main(["export-gains", "--help"])
    out = capsys.readouterr().out
    assert "examples:" in out and "hapticrig export-gains --model" in out


def test_json_prints_the_recommended_gains(tmp_path, capsys) -> None:
    out = tmp_path / "g.json"
    assert (
        main(
            [
                "export-gains",
                "--model",
                "phantom",
                "--td",
                "0.005",
                "--orders",
                "2",
                "--out",
                str(out),
                "--json",
            ]
        )
        == 0
    )
    rec = json.loads(capsys.readouterr().out)
    assert rec["n"] == 2 and rec["region"] == "B1"


def test_identify_export_run_on_sim_as_on_a_rig(tmp_path, capsys) -> None:
    # identify -> export-gains -> run --gains: the envelope binds to the serial of the
    # device identified and to the model file's bytes, so the same device with that
    # model file runs; another device or a re-identified file is refused by name
    model = tmp_path / "m" / "model.json"
    identify = ["identify", "--trials", "2", "--duration", "2", "--objective", "l2"]
    assert main([*identify, "--out", str(model), "--log-dir", str(tmp_path / "logs")]) == 0
    gains = tmp_path / "gains.json"
    assert main(["export-gains", "--model", str(model), "--orders", "2", "--out", str(gains)]) == 0
    env = load_envelope(gains)
    assert env["device_serial"].startswith("SIM-") and env["model_file"]["path"] == str(model)
    rec = env["recommended"]
    capsys.readouterr()
    device = f"sim://phantom#model={model}"
    assert _run(gains, rec["K_N_per_m"], rec, device=device) == 0
    assert _run(gains, rec["K_N_per_m"], rec, device="sim://phantom?td=0.005") == 2
    assert "not the connected device" in capsys.readouterr().err
    # a re-identified model file is not the one the envelope was exported from
    model.write_text(model.read_text().replace('"name"', '"name" ', 1))
    assert _run(gains, rec["K_N_per_m"], rec, device=device) == 2
    assert "is another file or was re-identified" in capsys.readouterr().err
