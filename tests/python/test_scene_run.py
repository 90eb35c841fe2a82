"""Running scenes: what is simulated, what is left out and why, measured vs predicted."""

from __future__ import annotations

import io
import json
from pathlib import Path

import pytest

from hapticrig.cli import main
from hapticrig.scene import load_scene, parse_scene
from hapticrig.scene_run import plan_scene, run_scene

ROOT = Path(__file__).resolve().parents[2]


def _scene(B, f0=30.0, n=2, **env):
    return parse_scene(
        {
            "scene": {"name": "t"},
            "device": {"uri": "sim://phantom?td=0.005"},
            "environment": {"type": "spring-damper", "K": 50.0, "B": 0.0, **env},
            "experiment": [{"type": "stability", "B": B, "f0": f0, "n": n}],
            "predictions": {"want": ["uncoupled-stability"]},
        }
    )


def test_fig20_scene_plans_36_settings_as_25_runs_because_b0_has_no_filter() -> None:
    plan = plan_scene(load_scene(ROOT / "calibration" / "phantom" / "fig20.toml"))
    assert plan.device == "sim://phantom?td=0.005"
    assert len(plan.configs) == 1 + 2 * 4 * 3
    zero = [c for c in plan.configs if c.B == 0.0]
    assert len(zero) == 1 and zero[0].n == 0 and zero[0].f0 is None
    assert len(zero[0].stands_for) == 12
    text = plan.describe()
    assert "left out: human impedance (uncoupled: nobody touches the device)" in text
    assert "left out: analysis: passivity (not asked for in [predictions])" in text
    assert "B = 0 has no velocity estimate or filter, so its 12 (f0, n) settings" in text


def test_b0_environment_prints_no_filter() -> None:
    text = plan_scene(_scene([0.0])).describe()
    assert "left out: velocity filter H(z)^n (no filter: B = 0)" in text
    assert "left out: velocity estimate D(z) (B = 0)" in text


def test_frictionless_device_leaves_out_coulomb_friction() -> None:
    plan = plan_scene(_scene([0.5]), device="sim://phantom?td=0.005&c=0")
    assert "left out: Coulomb friction (c = 0)" in plan.describe()


def test_run_scene_measures_the_friction_corrected_boundary() -> None:
    # Phantom with td = 5 ms: the ramp's K_max sits on the friction-corrected (21)
    out = io.StringIO()
    rows = []
    result = run_scene(
        _scene([0.0, 0.5]), stream=out, progress=False, rel_tol=2e-3, on_result=rows.append
    )
    assert len(result.rows) == len(rows) == 2
    for r in result.rows:
        assert r["measured"] == pytest.approx(r["predicted"], rel=0.02)
    assert "stability B=0.5" in out.getvalue()


def test_validate_scene_with_device_override_as_json(capsys) -> None:
    scene = ROOT / "calibration" / "phantom" / "fig21.toml"
    assert (
        main(
            [
                "validate",
                "--scene",
                str(scene),
                "--json",
                "--rel-tol",
                "0.01",
                "--device",
                "sim://phantom?delta=0.002&td=0",
            ]
        )
        == 0
    )
    captured = capsys.readouterr()
    d = json.loads(captured.out)
    assert d["device"] == "sim://phantom?delta=0.002&td=0"
    mal = [r for r in d["results"] if r["experiment"] == "malicious-touch"]
    assert len(mal) == 4
    for r in mal:
        assert r["measured"] == pytest.approx(r["predicted"], rel=0.05)
    assert "left out: delay stage (td = 0)" in captured.err


def test_scene_and_experiment_flags_conflict_with_the_fix(capsys) -> None:
    scene = str(ROOT / "calibration" / "phantom" / "fig20.toml")
    assert main(["validate", "--scene", scene, "--B", "1"]) == 2
    assert "--scene takes its experiments from the file; drop --B" in capsys.readouterr().err
    assert main(["validate", "--B", "1"]) == 2
    assert "validate needs --experiment, --f0, --n (or --scene FILE)" in capsys.readouterr().err


def test_a_wall_scene_plans_its_run_and_an_lti_scene_refuses_gain_searches() -> None:
    # Any environment is the law the experiments render: the wall of
    # rig/scenes/hid-wall.toml is planned as one run on its rig, with the
    # device's physical elements present; an LTI law has no gains to ramp.
    scene = load_scene(ROOT / "rig" / "scenes" / "hid-wall.toml")
    plan = plan_scene(scene)
    assert plan.device == "hid://1209:4852"
    assert [(c.kind, c.K, c.B, c.n) for c in plan.configs] == [("run", 400.0, 0.5, 2)]
    assert "left out: Coulomb friction" not in plan.describe()
    lti = parse_scene(
        {
            "scene": {"name": "lti"},
            "device": {"uri": "sim://phantom"},
            "environment": {"type": "lti", "num": [100.0], "den": [1.0]},
            "experiment": [{"type": "stability"}],
        },
        source="lti.toml",
    )
    with pytest.raises(ValueError, match=r"lti.toml: the stability experiment varies the law's "):
        plan_scene(lti)


def test_a_wall_scene_runs_on_the_simulator_with_the_loops_safety_monitor() -> None:
    # The hid-wall scene's law (a unilateral wall K = 400 N/m) on sim://phantom
    # for its run, nobody touching: it completes, and a wall at rest pushes nothing.
    scene = load_scene(ROOT / "rig" / "scenes" / "hid-wall.toml")
    out = io.StringIO()
    result = run_scene(scene, "sim://phantom", stream=out, progress=False)
    (row,) = result.rows
    assert row["experiment"] == "run" and row["reason"] == "completed"
    assert row["samples"] == 20000 and row["peak_force_N"] == 0.0
    assert "coupled-stability" in result.predictions


def test_predictions_are_computed_only_when_asked_and_match_the_analysis() -> None:
    import hapticrig as hr
    from hapticrig.analysis import uncoupled_k_max
    from hapticrig.scene_run import predict_scene

    root = Path(__file__).resolve().parents[2]
    model = hr.load_model("example")
    table1 = hr.load_scene(root / "calibration/example/table1.toml")
    pred = predict_scene(table1, model)
    assert set(pred) == set(table1.predictions)
    # Just inside the exact B1 boundary at the Table I node: stable, QE passive.
    assert pred["uncoupled-stability"]["stable"] is True
    assert pred["uncoupled-stability"]["K_max_N_per_m"] == pytest.approx(1062.06, rel=5e-4)
    assert pred["quantization"]["quantization_error_passive"] is True
    assert pred["quantization"]["l1_norm"] * model.delta < model.c
    assert pred["passivity"]["sampled_data_passive"] is False
    # At 1 Hz, far below sqrt(K/m), the rendered stiffness is the commanded one
    # (Sec. III-C); the damping bandwidth is the filter's cut-off w0.
    env = table1.environment
    assert pred["accuracy"]["K_eff_1Hz"] == pytest.approx(env.K, rel=0.02)
    assert pred["accuracy"]["damping_bandwidth_rad_s"] == pytest.approx(2 * 3.141592653589793 * 50)

    fig20 = hr.load_scene(root / "calibration/phantom/fig20.toml")
    only = predict_scene(fig20, hr.load_model("phantom"))
    assert list(only) == ["uncoupled-stability"]
    e = fig20.environment
    assert only["uncoupled-stability"]["K_max_N_per_m"] == pytest.approx(
        uncoupled_k_max(hr.load_model("phantom"), e.B, e.f0, e.n)
    )


def test_coupled_prediction_without_a_human_names_the_fix() -> None:
    import hapticrig as hr
    from hapticrig.scene import parse_scene
    from hapticrig.scene_run import predict_scene

    scene = parse_scene(
        {
            "device": {"uri": "sim://phantom"},
            "environment": {"type": "spring-damper", "K": 100.0},
            "predictions": {"want": ["coupled-stability"]},
        },
        source="c.toml",
    )
    with pytest.raises(ValueError, match=r"c.toml: prediction 'coupled-stability' needs a human"):
        predict_scene(scene, hr.load_model("phantom"))
