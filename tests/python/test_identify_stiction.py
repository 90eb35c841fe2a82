"""Stiction identified with the default excitation (issue #14).

Physics: a device whose friction breaks away at c_static above its sliding level c
(Karnopp stick in the simulator) only shows it when the handle comes to rest and is
pushed off again; a chirp rarely does that. The default excitation ends every trial
with breakaway cycles (a dwell at rest, then a slow force ramp in alternating
directions that stops as soon as the handle moves), so ``identify`` with the
structure selected on the held-out trial keeps stiction, with c_static within 10 %
of the truth and m within 1 %, c within 3 %, b within 15 % (the rigid bounds of
test_identify.py); on the same device without stiction it keeps no element, and
every breakaway ramp of a device with stiction ends above c_static (the handle
held until the ramp passed it).
"""

from __future__ import annotations

import math

import pytest

from hapticrig import DeviceModel
from hapticrig.identify import identify, make_excitation_options

PHANTOM = {"m": 0.094, "b": 0.10, "c": 0.11}
# Ceres fits on the host dominate: left out of the sanitizer run (.ci/sanitize).
pytestmark = pytest.mark.host_fit


@pytest.mark.parametrize(
    ("device", "truth", "c_static", "fit_options"),
    [
        ("sim://phantom?c_static=0.2", PHANTOM, 0.2, {}),
        ("sim://phantom", PHANTOM, None, {}),
    ],
    ids=["phantom-cs1.8c", "phantom-no-stiction"],
)
def test_stiction_is_kept_with_its_breakaway_force_only_where_the_device_has_it(
    device: str, truth: dict[str, float], c_static: float | None, fit_options: dict
) -> None:
    eo = make_excitation_options(duration_s=6.0, trials=2, rest_s=0.2)
    report = identify(device, objective="l2", excitation_options=eo, fit_options=fit_options)
    breakaways = report.excitation["breakaway"]
    assert breakaways["misses"] == 0
    assert len(breakaways["forces_N"]) == 2 * eo.breakaway_cycles
    res = report.results["l2"]
    assert res.m.mean == pytest.approx(truth["m"], rel=0.01)
    assert res.c.mean == pytest.approx(truth["c"], rel=0.03)
    assert res.b.mean == pytest.approx(truth["b"], rel=0.15)
    if c_static is None:
        assert report.structure == [], report.structure_report()
        return
    assert min(breakaways["forces_N"]) > c_static
    assert report.structure == ["stiction"], report.structure_report()
    assert "kept: stiction over rigid" in report.structure_report()
    assert report.to_json()["l2"]["c_static"]["mean"] == pytest.approx(c_static, rel=0.10)


def test_bad_breakaway_options_name_the_value_and_the_fix() -> None:
    with pytest.raises(ValueError, match=r"breakaway_cycles must be >= 0 \(0: none\), got -1"):
        make_excitation_options(breakaway_cycles=-1)
    with pytest.raises(
        ValueError, match="breakaway_cycle_s = 0.5 s leaves no time after the dwell"
    ):
        make_excitation_options(breakaway_cycle_s=0.5)
    with pytest.raises(ValueError, match="breakaway_ramp_N_per_s"):
        make_excitation_options(breakaway_ramp_N_per_s=0.0)


def test_structured_fit_gets_the_segment_bootstrap_and_fills_the_uncertainty_block(
    tmp_path,
) -> None:
    """The segment bootstrap of a structured (stiction) fit refits m, b, c and c_static on
    resampled segments: finite, positive spreads of the order of Ceres' covariance sigma
    (within a factor 10 either way), with the truth within 5 sigma, and the model file's
    uncertainty block records the resamples as it does for rigid fits."""
    eo = make_excitation_options(duration_s=3.0, trials=2, rest_s=0.2)
    report = identify(
        "sim://phantom?c_static=0.2",
        objective="l2",
        excitation_options=eo,
        structure="stiction",
        fit_options={"bootstrap": 8, "estimate_delay": True},
    )
    for f in report.results["l2"].fits:
        assert f.bootstrap_resamples == 8
        assert "segment bootstrap 8 resamples" in f.covariance_note
        assert f.std_bootstrap.td > 0.0  # estimated: the rigid start's bootstrap sigma
        for name in ("m", "b", "c"):
            sb, sc = getattr(f.std_bootstrap, name), getattr(f.std_covariance, name)
            assert math.isfinite(sb) and sb > 0.0, name
            assert 0.1 < sb / sc < 10.0, (name, sb, sc)
        assert f.estimate.m == pytest.approx(PHANTOM["m"], abs=5 * f.std_bootstrap.m + 1e-3)
        cs = f.elements_std_bootstrap.c_static
        assert math.isfinite(cs) and cs > 0.0
        assert math.isnan(f.elements_std_bootstrap.mode_f_hz)  # not in the structure
    model = report.model("l2")
    assert model.uncertainty["bootstrap_resamples"] == 8
    assert all(s > 0.0 for s in model.uncertainty["std"])
    path = tmp_path / "model.json"
    model.save(str(path))
    assert DeviceModel.load(str(path)).uncertainty == model.uncertainty
