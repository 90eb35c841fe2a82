"""The paper's validation figures as experiment sequences (experiments/paper_checks.py)."""

from __future__ import annotations

from types import SimpleNamespace

import pytest

from hapticrig.experiments.paper_checks import fig20_settings
from hapticrig.experiments.registry import Setting
from hapticrig.report.results import Fig21


def test_fig20_grid_measures_B0_once_for_every_filter_setting() -> None:
    # B = 0 has no velocity estimate, so no filter: one ramp (n = 0) stands for every
    # (f0, n) of the grid; each B > 0 is one ramp per (f0, n).
    grid = {"B": (0.0, 0.5), "f0": (30.0, 100.0), "n": (1, 2)}
    settings = fig20_settings(grid)
    assert settings[0] == (Setting(0.0, None, 0), [(30.0, 1), (30.0, 2), (100.0, 1), (100.0, 2)])
    assert [s for s, _ in settings[1:]] == [
        Setting(0.5, 30.0, 1),
        Setting(0.5, 30.0, 2),
        Setting(0.5, 100.0, 1),
        Setting(0.5, 100.0, 2),
    ]
    assert all(stands == [(s.f0, s.n)] for s, stands in settings[1:])
    assert len(fig20_settings({"B": (1.0,), "f0": (20.0,), "n": (3,)})) == 1  # no B = 0: no extra


def test_fig21_record_refuses_an_unknown_item_kind() -> None:
    fig21 = Fig21("sim://phantom", 30.0, 1, 1.5e-3, 0.0)
    item = SimpleNamespace(kind="coupled-trial", setting=Setting(0.2, 30.0, 1), result=None)
    with pytest.raises(ValueError, match="unknown Fig. 21 item kind 'coupled-trial'"):
        fig21.add(item)
    fig21.add(
        SimpleNamespace(
            kind="malicious-onset",
            setting=Setting(0.2, 30.0, 1),
            result=SimpleNamespace(onset_K=101.0),
            predicted_K=100.0,
        )
    )
    assert fig21.malicious[0].relative_error == pytest.approx(0.01)
