"""``hapticrig validate``: measured against predicted, as text, JSON and figures."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from hapticrig.cli import main


def _json(capsys, argv: list[str]) -> dict:
    assert main(argv) == 0
    return json.loads(capsys.readouterr().out)


def test_stability_json_has_the_measured_and_both_predicted_boundaries(capsys) -> None:
    # Phantom, td = 5 ms, B = 0.5, f0 = 30 Hz, n = 2 with friction: the
    # boundary sits on the friction-corrected value, 23 % above (21).
    d = _json(
        capsys,
        [
            "validate",
            "--experiment",
            "stability",
            "--B",
            "0.5",
            "--f0",
            "30",
            "--n",
            "2",
            "--td",
            "0.005",
            "--json",
        ],
    )
    for key in (
        "measured_K_max",
        "predicted_K_max",
        "predicted_K_max_friction",
        "impulse_velocity_m_s",
        "ratio",
    ):
        assert key in d
    assert d["device"] == "sim://phantom?td=0.005"
    assert d["impulse_velocity_m_s"] == 1.0
    assert d["ratio"] == pytest.approx(d["measured_K_max"] / d["predicted_K_max"])
    assert d["measured_K_max"] == pytest.approx(d["predicted_K_max_friction"], rel=0.01)
    assert d["ratio"] > 1.1


def test_stability_text_table_and_fig20_plot(capsys, tmp_path: Path) -> None:
    png = tmp_path / "fig20.png"
    assert (
        main(
            [
                "validate",
                "--device",
                "sim://phantom?c=0",
                "--experiment",
                "stability",
                "--B",
                "0",
                "1",
                "--f0",
                "50",
                "--n",
                "1",
                "--td",
                "0.005",
                "--plot",
                str(png),
            ]
        )
        == 0
    )
    out = capsys.readouterr().out
    assert "measured" in out and "(21)" in out and "friction" in out
    rows = [line.split() for line in out.splitlines() if line.strip().startswith(("0.00", "1.00"))]
    assert len(rows) == 2
    assert all(float(r[5]) == pytest.approx(1.0, abs=0.005) for r in rows)  # ratio column
    assert png.stat().st_size > 10_000


def test_limit_cycle_json_reports_cycle_amplitude_frequency_and_predictions(
    capsys, tmp_path: Path
) -> None:
    d = _json(
        capsys,
        [
            "validate",
            "--experiment",
            "malicious-touch",
            "--delta",
            "1.5e-3",
            "--B",
            "0.2",
            "--f0",
            "30",
            "--n",
            "1",
            "--K",
            "150",
            "--json",
        ],
    )
    assert d["limit_cycle"] is True
    assert d["amplitude_counts"] == 0.5
    assert d["frequency_hz"] == pytest.approx(500.0)
    assert d["predicted_limit_cycle"] is True
    assert d["predicted_onset_K"] == pytest.approx(109.08, abs=0.01)
    d = _json(
        capsys,
        [
            "validate",
            "--experiment",
            "uncoupled-limit-cycle",
            "--delta",
            "1.5e-3",
            "--B",
            "0.2",
            "--f0",
            "30",
            "--n",
            "1",
            "--K",
            "150",
            "350",
            "--json",
            "--plot",
            str(tmp_path / "fig21c.png"),
        ],
    )
    assert (tmp_path / "fig21c.png").stat().st_size > 10_000
    assert [r["limit_cycle"] for r in d["results"]] == [False, False]
    assert all("predicted_frequency_hz" in r and "amplitude_counts" in r for r in d["results"])


def test_malicious_onset_search_and_fig21_plot(capsys, tmp_path: Path) -> None:
    png = tmp_path / "fig21a.png"
    d = _json(
        capsys,
        [
            "validate",
            "--experiment",
            "malicious-touch",
            "--delta",
            "1.5e-3",
            "--B",
            "0",
            "--f0",
            "30",
            "--n",
            "1",
            "--json",
            "--plot",
            str(png),
        ],
    )
    assert d["ratio"] == pytest.approx(1.0, abs=0.01)
    assert d["limit_cycle"] is True and d["frequency_hz"] == pytest.approx(500.0)
    assert png.stat().st_size > 10_000


def test_bad_input_is_a_clear_error(capsys) -> None:
    assert (
        main(
            [
                "validate",
                "--device",
                "hid://1209:4852",
                "--experiment",
                "stability",
                "--B",
                "0",
                "--f0",
                "30",
                "--n",
                "1",
                "--td",
                "0.005",
            ]
        )
        == 2
    )
    assert "override a simulated device" in capsys.readouterr().err
    assert (
        main(
            [
                "validate",
                "--experiment",
                "malicious-touch",
                "--B",
                "0",
                "--f0",
                "30",
                "--n",
                "1",
                "--user",
                "human",
            ]
        )
        == 2
    )
    assert "onset search uses the primed user" in capsys.readouterr().err


def test_help_lists_examples(capsys) -> None:
    with pytest.raises(SystemExit):
        main(["validate", "--help"])
    out = capsys.readouterr().out
    assert "examples:" in out and "--experiment stability" in out and "malicious-touch" in out


def test_validate_runs_a_wall_and_an_lti_law_through_the_loop(capsys, tmp_path: Path) -> None:
    # --law picks the law family the experiment renders: the unilateral wall at
    # its gains, or a fixed LTI law Q(z) = 100 - 90 z^-1 (a spring of 10 N/m
    # plus a damper of 90 N/m per sample), 0.5 s each on the simulated Phantom.
    wall = ["validate", "--experiment", "run", "--law", "wall", "--K", "400", "--B", "0.5"]
    wall += ["--f0", "50", "--n", "2", "--duration", "0.5", "--json"]
    d = _json(capsys, wall)
    assert d["reason"] == "completed" and d["samples"] == 500
    law = tmp_path / "law.json"
    law.write_text(json.dumps({"num": [100.0, -90.0], "den": [1.0]}))
    argv = ["validate", "--experiment", "run", "--law", f"lti:{law}", "--duration", "0.5"]
    d = _json(capsys, [*argv, "--json"])
    assert d["reason"] == "completed" and d["samples"] == 500
    assert main([*argv, "--B", "1"]) == 2
    assert "is a fixed LTI law: drop --B" in capsys.readouterr().err
    stab = ["validate", "--experiment", "stability", "--law", f"lti:{law}"]
    assert main(stab) == 2
    assert "the stability experiment varies K, B, f0, n" in capsys.readouterr().err


def test_flags_that_do_not_apply_to_the_experiment_are_named(capsys) -> None:
    argv = ["validate", "--experiment", "malicious-touch", "--B", "0", "--f0", "30", "--n", "1"]
    assert main([*argv, "--v0", "0.3"]) == 2
    assert "--v0 does not apply to the malicious-touch experiment; drop it" in (
        capsys.readouterr().err
    )
