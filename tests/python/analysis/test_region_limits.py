"""The stiffness a region allows from K = 0 up (python/hapticrig/analysis/region_limits.py)."""

from __future__ import annotations

import pytest

from hapticrig.analysis import uncoupled_k_max
from hapticrig.analysis.region_limits import region_k_limit
from hapticrig.device import device_model


def test_region_limit_is_the_smaller_of_stability_and_quantization_passivity() -> None:
    # B1 = uncoupled stable (21) and quantization-error passive (44): at small B
    # stability binds, and a B1 limit never exceeds the B2 (52) limit.
    m = device_model("sim://phantom?td=0.005")
    k1 = region_k_limit(m, 0.5, 30.0, 2, "B1")
    assert k1 == pytest.approx(uncoupled_k_max(m, 0.5, 30.0, 2), rel=1e-9)
    assert region_k_limit(m, 5.0, 60.0, 2, "B1") <= region_k_limit(m, 5.0, 60.0, 2, "B2")
    # A regions add sampled-data passivity (13): never above the B region's limit
    assert region_k_limit(m, 5.0, 60.0, 2, "A1") <= region_k_limit(m, 5.0, 60.0, 2, "B1")


def test_unstable_and_malformed_regions_are_refused_with_the_fix() -> None:
    m = device_model("sim://phantom?td=0.005")
    with pytest.raises(ValueError, match="region 'C1' is uncoupled-unstable; export A1..A4"):
        region_k_limit(m, 0.5, 30.0, 2, "C1")
    with pytest.raises(ValueError, match="Z9"):
        region_k_limit(m, 0.5, 30.0, 2, "Z9")
