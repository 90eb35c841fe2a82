"""K-B boundary curves and plots (Figs. 7, 9, 13, 17, 18)."""

from __future__ import annotations

import numpy as np
import pytest

from hapticrig.analysis import (
    HumanImpedance,
    boundary_curves,
    malicious_k_max,
    plot_boundaries,
    plot_region_envelope,
    region_envelope,
    uncoupled_k_max,
)


def test_curves_equal_the_pointwise_boundaries(phantom):
    Bs = np.array([0.0, 1.0, 4.0])
    c = boundary_curves(phantom, 30.0, 1, Bs, humans={"grasp": HumanImpedance(0.2, 5.0, 300.0)})
    for i, B in enumerate(Bs):
        assert c.uncoupled_stability[i] == pytest.approx(uncoupled_k_max(phantom, B, 30.0, 1))
        assert c.malicious_touch[i] == pytest.approx(malicious_k_max(phantom, B, 30.0, 1))
    # Fig. 9 / 13: damping shrinks the passive range but widens the stable one.
    assert c.sampled_data_passivity[1] < c.sampled_data_passivity[0]
    assert c.uncoupled_stability[1] > c.uncoupled_stability[0]
    assert np.all(c.coupled["grasp"] > 0)


def test_pngs_are_written(tmp_path, example):
    c = boundary_curves(example, 50.0, 2, np.linspace(0, 10, 5))
    p = plot_boundaries(c, tmp_path / "kb.png")
    env = region_envelope(example, ("A1", "B1"), np.linspace(0, 20, 5), np.array([50.0, 100.0]))
    q = plot_region_envelope(env, tmp_path / "env.png")
    for path in (p, q):
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # Fig. 7: B1 reaches far beyond A1 once damping is added.
    assert env["B1"].max() > 5 * env["A1"].max()


def test_region_envelope_of_a_model_with_elements_uses_the_general_plant(make_device):
    # Node by node with the element plant: a mode at 1 MHz is invisible (the rigid grid's
    # envelope to 1e-8), an amplifier lag of 150 Hz lowers the stability-bound B1 envelope.
    B, f0 = [0.5, 2.0, 5.0], [30.0, 100.0]
    kw = dict(regions=("B1", "B2"), B=B, f0=f0, orders=(1, 2))
    rigid = region_envelope(make_device(td=1e-3), **kw)
    stiff = make_device(td=1e-3, mode_f_hz=1e6, mode_zeta=0.05, mode_mass_ratio=0.3)
    env = region_envelope(stiff, **kw)
    for region in ("B1", "B2"):
        np.testing.assert_allclose(env[region], rigid[region], rtol=1e-8)
    lag = region_envelope(make_device(td=1e-3, amp_bw_hz=150.0), **kw)
    assert np.all(lag["B1"] < rigid["B1"])


def test_only_the_named_curves_are_computed_and_a_wrong_name_is_refused(phantom) -> None:
    model = phantom
    Bs = np.linspace(0.0, 2.0, 5)
    full = boundary_curves(model, 70.0, 2, Bs)
    part = boundary_curves(model, 70.0, 2, Bs, only={"uncoupled_stability", "malicious_touch"})
    np.testing.assert_array_equal(part.uncoupled_stability, full.uncoupled_stability)
    np.testing.assert_array_equal(part.malicious_touch, full.malicious_touch)
    assert np.isnan(part.sampled_data_passivity).all()
    assert (
        np.isnan(part.quantization_passivity).all() and np.isnan(part.uncoupled_limit_cycles).all()
    )
    with pytest.raises(ValueError, match=r"only: unknown curve\(s\) \['stability'\]; choose from"):
        boundary_curves(model, 70.0, 2, Bs, only={"stability"})
