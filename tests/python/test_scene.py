"""Scene files (python/hapticrig/scene.py): parsing, errors, what is modelled."""

from __future__ import annotations

from pathlib import Path

import pytest

from hapticrig.scene import SceneError, load_scene, parse_scene

ROOT = Path(__file__).resolve().parents[2]
SHIPPED = sorted([*ROOT.glob("calibration/*/*.toml"), *ROOT.glob("rig/scenes/*.toml")])


def _scene(**env: object) -> dict[str, object]:
    environment = {"type": "spring-damper", "K": 100.0, **env}
    return {"device": {"uri": "sim://phantom"}, "environment": environment}


@pytest.mark.parametrize("path", SHIPPED, ids=[p.name for p in SHIPPED])
def test_every_shipped_scene_parses(path: Path) -> None:
    scene = load_scene(path)
    assert scene.device
    assert scene.experiments


def test_fig20_scene_is_the_papers_setting() -> None:
    s = load_scene(ROOT / "calibration/phantom/fig20.toml")
    assert s.device == "sim://phantom?td=0.005"
    (exp,) = s.experiments
    assert exp.kind == "stability"
    assert exp.params["f0"] == [20.0, 30.0, 50.0, 100.0]


def test_pure_spring_uncoupled_scene_models_no_filter_no_human_no_delay() -> None:
    s = parse_scene(_scene(B=0.0))
    elements = {e.name: e for e in s.model_elements(c=0.11, delta=52.5e-6, td=0.0)}
    assert not elements["velocity filter H(z)^n"].included
    assert elements["velocity filter H(z)^n"].reason == "no filter: B = 0"
    assert not elements["velocity estimate D(z)"].included
    assert not elements["delay stage"].included
    assert elements["delay stage"].reason == "td = 0"
    assert not elements["human impedance"].included
    assert elements["human impedance"].reason == "uncoupled: nobody touches the device"
    assert elements["Coulomb friction"].included
    assert not elements["analysis: passivity"].included


def test_filter_is_modelled_only_with_damping_and_order() -> None:
    with_filter = parse_scene(_scene(B=0.5, f0=30.0, n=2))
    assert with_filter.environment.has_velocity_filter
    no_order = parse_scene(_scene(B=0.5))
    assert no_order.environment.has_velocity_estimate
    assert not no_order.environment.has_velocity_filter


def test_errors_name_the_field_and_the_fix() -> None:
    with pytest.raises(SceneError, match=r"\[environment\].f0 must be a positive cut-off in Hz"):
        parse_scene(_scene(B=1.0, f0=-5.0, n=1), source="s.toml")
    with pytest.raises(SceneError, match=r"s.toml: \[environment\] has filter order n = 2 but no"):
        parse_scene(_scene(B=1.0, n=2), source="s.toml")
    with pytest.raises(SceneError, match=r"unknown field 'Kp' in \[environment\]; allowed: type"):
        parse_scene(_scene(Kp=3.0))
    with pytest.raises(SceneError, match=r"\[environment\].type = 'spring' is not one of"):
        parse_scene({"device": {"uri": "sim://x"}, "environment": {"type": "spring"}})
    with pytest.raises(SceneError, match=r"needs exactly one of 'uri'"):
        parse_scene({"device": {}, "environment": {"type": "wall", "K": 1.0}})
    bad_pred = {**_scene(), "predictions": {"want": ["stabilty"]}}
    with pytest.raises(SceneError, match=r"unknown prediction 'stabilty'; choose from passivity"):
        parse_scene(bad_pred)
    bad_hand = {**_scene(), "interaction": {"type": "human", "k_h": -1.0}}
    with pytest.raises(SceneError, match=r"\[interaction\].k_h must be >= 0 N/m"):
        parse_scene(bad_hand)


def test_invalid_toml_names_the_file(tmp_path: Path) -> None:
    bad = tmp_path / "broken.toml"
    bad.write_text("[device\nuri = 3")
    with pytest.raises(SceneError, match="broken.toml: not valid TOML"):
        load_scene(bad)
    with pytest.raises(FileNotFoundError, match="does not exist"):
        load_scene(tmp_path / "missing.toml")


def test_model_file_is_resolved_relative_to_the_scene(tmp_path: Path) -> None:
    (tmp_path / "scene.toml").write_text(
        '[device]\nmodel = "dev/model.json"\n[environment]\ntype = "wall"\nK = 10.0\n'
    )
    s = load_scene(tmp_path / "scene.toml")
    assert s.device == f"sim://{(tmp_path / 'dev/model.json').resolve()}"


def test_an_experiment_table_takes_only_its_options_and_names_them() -> None:
    # The fields of an [[experiment]] table are the law settings and the fields of
    # that experiment's options in the registry (the run's duration as `duration`).
    def scene(**table):
        return {
            "scene": {"name": "t"},
            "device": {"uri": "sim://phantom"},
            "environment": {"type": "spring-damper", "K": 50.0},
            "experiment": [table],
        }

    s = parse_scene(scene(type="uncoupled-limit-cycle", B=0.2, grid_points=10), source="t.toml")
    assert s.experiments[0].params == {"B": 0.2, "grid_points": 10}
    parse_scene(scene(type="run", duration=2.0), source="t.toml")
    with pytest.raises(
        SceneError, match=r"t.toml: unknown field 'grid_points' in \[experiment\[0\]\]"
    ):
        parse_scene(scene(type="stability", grid_points=10), source="t.toml")
