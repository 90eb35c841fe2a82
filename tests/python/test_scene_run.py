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


def test_wall_scene_is_refused_by_the_spring_damper_experiments() -> None:
    scene = load_scene(ROOT / "rig" / "scenes" / "hid-wall.toml")
    with pytest.raises(ValueError, match="type = 'wall' cannot be run by them yet; use type = "):
        plan_scene(scene)
