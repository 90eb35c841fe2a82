"""Model only what a scene requires (python/hapticrig/plant_relevance.py, Scene.reduce_device).

The rule: a mode or amplifier lag is kept when it moves the uncoupled stability
boundary K_max of (21) (exact closed loop of the ZOH plant with the element) by
more than eps = 1 %; jitter when its variance exceeds eps of the quantizer's
Delta^2/12; stiction when c_static > (1 + eps) c.
"""

from __future__ import annotations

import numpy as np
import pytest

from hapticrig.analysis.stability import uncoupled_k_max
from hapticrig.device import DeviceSpec, device_model
from hapticrig.experiments import LawSpec
from hapticrig.experiments.trials import InitialVelocity, run_at_gains
from hapticrig.plant_relevance import assess_elements, loop_band, stability_boundary
from hapticrig.scene import parse_scene
from hapticrig.scene_run import plan_scene, predict_scene

FAR_MODE = "mode_f_hz=2000&mode_zeta=0.05&mode_mass_ratio=0.3"
NEAR_MODE = "mode_f_hz=20&mode_zeta=0.05&mode_mass_ratio=0.5"
LAW = LawSpec("spring-damper", K=350.0, B=0.2, f0=30.0, n=1)


def _scene(uri: str, want: list[str] | None = None) -> object:
    return parse_scene(
        {
            "device": {"uri": uri},
            "environment": {"type": "spring-damper", "K": 350.0, "B": 0.2, "f0": 30.0, "n": 1},
            "experiment": [{"type": "stability", "B": [0.2]}],
            "predictions": {"want": want or ["uncoupled-stability"]},
        },
        source="t.toml",
    )


@pytest.mark.parametrize(
    ("td", "B", "f0", "n"), [(0.0, 0.2, 30.0, 1), (0.005, 0.5, 50.0, 2), (0.002, 0.0, None, 0)]
)
def test_rigid_boundary_is_the_analysis_k_max(
    td: float, B: float, f0: float | None, n: int
) -> None:
    """The exact closed loop the rule uses reproduces (21)'s K_max of the rigid plant."""
    model = device_model(f"sim://phantom?td={td}")
    law = LawSpec("spring-damper", K=100.0, B=B, f0=f0, n=n)
    assert stability_boundary(model, law) == pytest.approx(
        uncoupled_k_max(model, B, f0, n), rel=1e-6
    )


def test_lti_gain_margin_times_k_is_the_spring_k_max() -> None:
    """For Q = K (a pure spring as a general LTI law) the gain margin is K_max / K."""
    model = device_model("sim://phantom?td=0.002")
    margin = stability_boundary(model, LawSpec("lti", num=(100.0,), den=(1.0,)))
    assert 100.0 * margin == pytest.approx(uncoupled_k_max(model, 0.0, None, 0), rel=1e-6)


def test_far_mode_is_dropped_and_the_scene_equals_the_rigid_one() -> None:
    """A 2 kHz mode (114 x the 17.6 Hz phase crossover) moves K_max by < 1 %: dropped;
    the scene's device, predictions and simulated run are then the rigid device's."""
    rigid_uri = "sim://phantom?delta=0.0015"
    scene = _scene(f"{rigid_uri}&{FAR_MODE}")
    plan = plan_scene(scene)
    (mode,) = [e for e in plan.left_out if e.name == "structural mode"]
    assert "moves the uncoupled K_max (21) by" in mode.reason and "<= 1 %" in mode.reason
    assert "left out: structural mode (structural mode at 2000 Hz" in plan.describe()
    reduced = DeviceSpec.parse(plan.device).model()
    assert not reduced.has_elements
    rigid = device_model(rigid_uri)
    assert predict_scene(scene, reduced) == predict_scene(scene, rigid)
    runs = [
        run_at_gains(
            uri,
            K=350.0,
            B=0.2,
            f0=30.0,
            n=1,
            duration_s=0.3,
            excitation=InitialVelocity(0.3),
        )
        for uri in (plan.device, rigid_uri)
    ]
    np.testing.assert_array_equal(runs[0].x_hat, runs[1].x_hat)
    np.testing.assert_array_equal(runs[0].F_a, runs[1].F_a)


def test_near_mode_is_kept_and_moves_k_max() -> None:
    """A 20 Hz mode with half the mass in the handle more than doubles K_max: kept."""
    uri = f"sim://phantom?delta=0.0015&{NEAR_MODE}"
    plan = plan_scene(_scene(uri))
    assert plan.device == uri
    (mode,) = [e for e in plan.elements if e.name == "structural mode"]
    assert mode.included and "> 1 %" in mode.reason
    model = device_model(uri)
    assert stability_boundary(model, LAW, mode=True) > 2.0 * stability_boundary(model, LAW)


def test_amplifier_lag_far_above_crossover_still_matters() -> None:
    """A 1 kHz lag is 57 x the band yet cuts K_max from 538 to 417 N/m (the loop's phase is
    flat near -180 deg): kept. A 50 kHz lag moves it by 0.6 %: dropped."""
    near = assess_elements(device_model("sim://phantom?delta=0.0015&amp_bw_hz=1000"), LAW)
    (lag,) = near.decisions
    assert lag.kept and lag.effect == pytest.approx(1.0 - 416.7 / 538.47, abs=1e-3)
    far = assess_elements(device_model("sim://phantom?delta=0.0015&amp_bw_hz=50000"), LAW)
    assert [d.kept for d in far.decisions] == [False]


def test_jitter_and_stiction_thresholds() -> None:
    """Jitter is kept above sigma = sqrt(0.01 / 12) = 0.029 counts, stiction above 1.01 c."""

    def kept(keys: str) -> bool:
        (d,) = assess_elements(device_model(f"sim://phantom?delta=0.0015&{keys}"), LAW).decisions
        return d.kept

    assert not kept("enc_jitter_counts=0.028") and kept("enc_jitter_counts=0.03")
    assert not kept("c_static=0.111") and kept("c_static=0.2")


def test_nyquist_predictions_widen_the_band() -> None:
    """Asking for quantization (evaluated at z = -1) makes the band the Nyquist frequency;
    the 2 kHz mode then changes the device's receptance below 500 Hz by > 1 %: kept."""
    model = device_model(f"sim://phantom?delta=0.0015&{FAR_MODE}")
    assert loop_band(model, LAW).band_hz == pytest.approx(17.6, abs=0.1)
    assert loop_band(model, LAW, to_nyquist=True).band_hz == 500.0
    plan = plan_scene(_scene(f"sim://phantom?delta=0.0015&{FAR_MODE}", ["quantization"]))
    (mode,) = [e for e in plan.elements if e.name == "structural mode"]
    assert mode.included and "receptance below Nyquist" in mode.reason


def test_an_element_that_matters_for_any_experiment_is_kept() -> None:
    """A 30 kHz lag adds 1/(2 pi 30 kHz) = 5.3 us to the loop's T/2 = 500 us of effective
    delay: K_max moves by 0.97 % at the environment's law (dropped alone) but by 1.04 %
    with an experiment's B = 2 Ns/m: the scene keeps it, with the largest figure."""
    uri = "sim://phantom?delta=0.0015&amp_bw_hz=30000"
    alone = _scene(uri)
    assert [d.kept for d in alone.plant_relevance(device_model(uri)).decisions] == [False]
    data = {
        "device": {"uri": uri},
        "environment": {"type": "spring-damper", "K": 350.0, "B": 0.2, "f0": 30.0, "n": 1},
        "experiment": [{"type": "stability", "B": [0.2, 2.0], "f0": [30.0, 300.0]}],
    }
    scene = parse_scene(data, source="t.toml")
    assert len(scene.laws()) == 4
    (lag,) = scene.plant_relevance(device_model(uri)).decisions
    assert lag.kept and lag.effect > 0.0104 and lag.reason.endswith("(> 1 %)")


def test_a_hand_on_the_device_keeps_the_mode() -> None:
    """The hand acts on the handle side: the far mode dropped uncoupled is kept with a human."""
    data = {
        "device": {"uri": f"sim://phantom?delta=0.0015&{FAR_MODE}"},
        "environment": {"type": "spring-damper", "K": 350.0, "B": 0.2, "f0": 30.0, "n": 1},
        "interaction": {"type": "human", "m_h": 0.2, "b_h": 2.0, "k_h": 100.0},
        "experiment": [{"type": "stability"}],
    }
    plan = plan_scene(parse_scene(data, source="t.toml"))
    (mode,) = [e for e in plan.elements if e.name == "structural mode"]
    assert mode.included and "the hand acts on the handle side" in mode.reason


def test_rigid_device_needs_no_decision() -> None:
    """Without elements nothing is computed (a fractional delay, which the discrete
    analysis refuses, does not matter) and the scene's device is unchanged."""
    rel = assess_elements(device_model("sim://phantom?td=0.0015"), LAW)
    assert rel.band is None and rel.decisions == ()
    assert plan_scene(_scene("sim://phantom?td=0.0015")).device == "sim://phantom?td=0.0015"


def test_errors_name_the_value_and_the_fix() -> None:
    with pytest.raises(ValueError, match=r"tolerance must be in \(0, 1\).*got 2"):
        assess_elements(device_model("sim://phantom"), LAW, tolerance=2.0)
    with pytest.raises(ValueError, match=r"only a simulated device's elements can be dropped"):
        _scene("sim://phantom").reduce_device("hid://1209:4852/X")
