"""``--confidence P`` of ``limits``, ``classify`` and ``export-gains``: the confident
limits are reported beside the nominal ones with the probability and method, the
envelope says it was built on them, and a P outside (0, 1) is refused naming it."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from hapticrig.cli import main
from hapticrig.envelope import check_gains, load_envelope
from hapticrig.model import load_model


@pytest.fixture(scope="module")
def model_file(tmp_path_factory) -> Path:
    """The Phantom with the uncertainty block of an identification (small sigmas)."""
    d = load_model("phantom").to_dict()
    d["uncertainty"] = {
        "parameters": ["m_kg", "b_Ns_per_m", "c_N"],
        "covariance": [[4e-6, 0.0, 0.0], [0.0, 2.5e-5, 0.0], [0.0, 0.0, 4e-6]],
        "method": "test",
    }
    path = tmp_path_factory.mktemp("model") / "model.json"
    path.write_text(json.dumps(d))
    return path


def test_limits_report_the_confident_limit_below_the_nominal_one(model_file, capsys) -> None:
    argv = ["limits", "--device", str(model_file), "--grid", "paper", "--orders", "2"]
    assert main([*argv, "--regions", "B1", "--confidence", "0.99", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    b1 = d["regions"]["B1"]
    assert d["confidence"] == 0.99
    assert d["uncertainty_method"]["name"] == "ellipsoid"
    assert d["uncertainty_method"]["parameters_source"] == "model uncertainty"
    assert 0 < b1["K_max_confident"] < b1["K_max"]
    assert main([*argv, "--regions", "B1", "--confidence", "0.99"]) == 0
    assert "K_max at P = 0.99: " in capsys.readouterr().out


def test_classify_says_whether_k_is_inside_with_the_probability(model_file, capsys) -> None:
    argv = ["classify", "--device", str(model_file), "--B", "1.05", "--f0", "70", "--n", "2"]
    assert main([*argv, "--K", "1000", "--confidence", "0.99", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["confident_region"] == "B1" and d["inside_with_confidence"] is True
    assert (
        main(
            [
                *argv,
                "--K",
                f"{0.5 * (d['K_max_confident'] + 1751.8):.1f}",
                "--confidence",
                "0.99",
                "--json",
            ]
        )
        == 0
    )
    assert json.loads(capsys.readouterr().out)["inside_with_confidence"] is False


def test_export_gains_confidence_builds_the_envelope_on_the_confident_limits(
    model_file, tmp_path
) -> None:
    out = tmp_path / "gains.json"
    argv = ["export-gains", "--model", str(model_file), "--region", "B1", "--orders", "2"]
    assert main([*argv, "--confidence", "0.99", "--out", str(out)]) == 0
    env = load_envelope(out)
    assert env["limit_basis"]["method"] == "confidence"
    assert env["limit_basis"]["confidence"] == 0.99 and env["limit_basis"]["margin"] == 1.0
    for r in env["regions"]:
        assert r["K_N_per_m"][1] == pytest.approx(
            min(r["stability_limit_N_per_m"], r["confident_limit_N_per_m"])
        )
    rec = env["recommended"]
    assert rec["probability"] == 0.99 and rec["basis"] == "confidence"
    assert check_gains(env, rec["K_N_per_m"], rec["B_Ns_per_m"], rec["f0_Hz"], rec["n"]).inside
    over = check_gains(env, 1.01 * rec["K_N_per_m"], rec["B_Ns_per_m"], rec["f0_Hz"], rec["n"])
    assert not over.inside
    assert "limit that holds with probability 0.99, " in over.violations[0]


@pytest.mark.parametrize("p", ["0", "1", "1.5", "-0.2"])
def test_confidence_outside_the_open_unit_interval_is_refused(model_file, p, capsys) -> None:
    for argv in (
        ["limits", "--device", str(model_file), "--grid", "paper"],
        ["classify", "--device", str(model_file), "--K", "100"],
        ["export-gains", "--model", str(model_file), "--out", "x.json"],
    ):
        assert main([*argv, "--confidence", p]) != 0
        err = capsys.readouterr().err
        assert (
            f"--confidence must be a probability in the open interval (0, 1), got {float(p)}" in err
        )
        assert "e.g. --confidence 0.99" in err


def test_confidence_for_a_model_without_uncertainty_names_the_fix(tmp_path, capsys) -> None:
    d = load_model("phantom").to_dict()
    for k in ("m_std_kg", "b_std_Ns_per_m", "c_std_N"):
        d[k] = None
    path = tmp_path / "bare.json"
    path.write_text(json.dumps(d))
    assert main(["limits", "--device", str(path), "--grid", "paper", "--confidence", "0.9"]) != 0
    assert "records no uncertainty" in capsys.readouterr().err
