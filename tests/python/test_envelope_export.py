"""A region's envelope (python/hapticrig/envelope_export.py): its recommended gains sit
just under margin x the stiffest gains of the region, inside the envelope, and the
envelope is bound to the serial and model file it is given."""

from __future__ import annotations

import pytest

from hapticrig import load_model
from hapticrig.analysis.region_limits import region_k_limit
from hapticrig.envelope import check_gains, model_file_hash
from hapticrig.envelope_export import export_region_envelope
from hapticrig.model import calibration_dir


def test_recommended_gains_are_margin_times_the_region_limit_and_bound_to_the_device() -> None:
    path = calibration_dir() / "phantom" / "model.json"
    model = load_model(path)
    env = export_region_envelope(
        model, "B1", margin=0.7, orders=(2,), device_serial="RIG-7", model_file=path
    )
    rec = env["recommended"]
    # the small cell around the optimum: 0.7 x the minimum of the region limit over it
    assert 0.65 * rec["stiffest_K_N_per_m"] < rec["K_N_per_m"] <= 0.7 * rec["stiffest_K_N_per_m"]
    limit = region_k_limit(model, rec["B_Ns_per_m"], rec["f0_Hz"], rec["n"], "B1")
    assert rec["K_N_per_m"] <= 0.7 * limit * (1 + 1e-9)
    assert env["device_serial"] == "RIG-7"
    assert env["model_file"]["hash"] == model_file_hash(path)
    ok = check_gains(
        env, rec["K_N_per_m"], rec["B_Ns_per_m"], rec["f0_Hz"], 2, device_serial="RIG-7"
    )
    assert ok.inside, ok.violations
    other = check_gains(env, 1.0, rec["B_Ns_per_m"], rec["f0_Hz"], 2, device_serial="RIG-8")
    assert not other.inside and "serial 'RIG-7'" in other.violations[0]


def test_bad_margin_and_empty_or_unstable_regions_are_refused() -> None:
    model = load_model("phantom")
    with pytest.raises(ValueError, match=r"--margin must be in \(0, 1\], got 1.5"):
        export_region_envelope(model, "B1", margin=1.5)
    with pytest.raises(ValueError, match="region 'C1' is uncoupled-unstable; export A1..A4"):
        export_region_envelope(model, "C1", orders=(1,))
