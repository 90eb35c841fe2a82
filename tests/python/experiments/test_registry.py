"""The experiment registry (python/hapticrig/experiments/registry.py): one definition each.

Every registered experiment carries its options, run, prediction, row and
table; validate and scenes read the same entry, so the onset grid of the
limit-cycle search is the experiment's own options in both. Bad option
names and law families are refused naming the fix.
"""

from __future__ import annotations

import math

import pytest

from hapticrig.analysis.quantization import malicious_k_max, uncoupled_lc_k_max
from hapticrig.analysis.stability import uncoupled_k_max
from hapticrig.experiments import (
    EXPERIMENTS,
    LawSpec,
    LimitCycleOptions,
    Setting,
    device_model,
    experiment,
    onset_grid,
)
from hapticrig.scene import EXPERIMENT_TYPES

FIG21 = "sim://phantom?delta=1.5e-3"


def test_every_experiment_is_defined_once_with_all_its_parts() -> None:
    assert list(EXPERIMENTS) == [
        "stability",
        "uncoupled-limit-cycle",
        "malicious-touch",
        "impulse-run",
        "run",
    ]
    assert EXPERIMENT_TYPES == tuple(EXPERIMENTS)  # scenes accept exactly these
    for name, e in EXPERIMENTS.items():
        assert e.name == name and e.description and e.columns and e.result_types
        assert callable(e.run) and callable(e.predict) and callable(e.row)
        e.options()  # the defaults are the protocol


def test_predictions_are_the_analysis_boundaries() -> None:
    model = device_model(FIG21)
    s = Setting(0.2, 30.0, 1)
    unc, mal = experiment("uncoupled-limit-cycle"), experiment("malicious-touch")
    assert unc.predict(model, s, unc.options()) == uncoupled_lc_k_max(model, 0.2, 30.0, 1)
    assert mal.predict(model, s, mal.options()) == malicious_k_max(model, 0.2, 30.0, 1)
    assert math.isnan(experiment("run").predict(model, s, None))


def test_the_onset_grid_comes_from_the_experiments_options() -> None:
    # 40 stiffnesses from 0.02 to 0.995 of the stability boundary (21), by default;
    # the same grid wherever the experiment runs.
    model = device_model(FIG21)
    k_max = uncoupled_k_max(model, 0.2, 30.0, 1)
    grid = onset_grid(model, 0.2, 30.0, 1)
    assert len(grid) == 40
    assert grid[0] == pytest.approx(0.02 * k_max) and grid[-1] == pytest.approx(0.995 * k_max)
    coarse = onset_grid(model, 0.2, 30.0, 1, LimitCycleOptions(grid_points=5))
    assert len(coarse) == 5 and coarse[-1] == pytest.approx(grid[-1])
    with pytest.raises(ValueError, match="grid_points >= 2"):
        onset_grid(model, 0.2, 30.0, 1, LimitCycleOptions(grid_points=1))


def test_options_and_names_are_checked_with_the_fix() -> None:
    stab = experiment("stability")
    assert stab.options(rel_tol=1e-2, impulse_velocity_m_s=None).rel_tol == 1e-2
    with pytest.raises(ValueError, match=r"'stability' has no option user; its options are "):
        stab.options(user="human")
    with pytest.raises(ValueError, match=r"'fig20' is not registered; choose from stability"):
        experiment("fig20")


def test_law_specs_parse_and_refuse_what_they_cannot_be(tmp_path) -> None:
    assert LawSpec.parse("wall:0.01") == LawSpec("wall", wall_position=0.01)
    law = tmp_path / "law.json"
    law.write_text('{"num": [100.0, -90.0], "den": [1.0]}')
    lti = LawSpec.parse(f"lti:{law}")
    assert (lti.kind, lti.num, lti.den, lti.has_gains) == ("lti", (100.0, -90.0), (1.0,), False)
    with pytest.raises(ValueError, match=r"law 'spring' is not understood; use spring-damper"):
        LawSpec.parse("spring")
    with pytest.raises(ValueError, match=r"'num' must be a non-empty list of finite numbers"):
        law.write_text('{"num": [], "den": [1.0]}')
        LawSpec.parse(f"lti:{law}")
    with pytest.raises(ValueError, match="an LTI law has no gains K, B, f0, n to set"):
        lti.with_gains(K=100.0)


def test_a_fixed_k_trial_and_a_run_give_table_rows() -> None:
    unc = experiment("uncoupled-limit-cycle")
    r = unc.run(FIG21, Setting(0.2, 30.0, 1, K=150.0), unc.options(), None, False)
    row = unc.row(r)
    assert row["K"] == 150.0 and row["limit_cycle"] is False
    assert row["predicted"] == pytest.approx(uncoupled_lc_k_max(device_model(FIG21), 0.2, 30, 1))
    table = unc.table([row]).splitlines()
    assert table[0].split()[:5] == ["B", "f0", "n", "K", "cycle"]
    assert table[1].split()[3:5] == ["150.000", "False"]
    run = experiment("run")
    wall = Setting(0.5, 50.0, 2, K=400.0, law=LawSpec("wall"))
    res = run.run("sim://phantom", wall, run.options(duration_s=0.5), None, False)
    assert res.reason == "completed" and res.samples == 500
