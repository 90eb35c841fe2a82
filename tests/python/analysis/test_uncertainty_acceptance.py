"""Acceptance of confident gains on the simulator (issue #13).

Physics checked: devices identified from short records (2 trials of 3 s of chirp
without the breakaway cycles, 0.02 N of force noise, segment bootstrap on) get a B1
limit at P = 0.99 that is at or below the *true* device's exact B1 limit at the same
B, f0, n (the true device is the simulator's plant); the recommended gains of an
envelope built on that probability run on the true device, kicked by impulses,
without instability or limit cycle; and on 10 s records the confident limit is
within 15 % of the true limit (the method is not more conservative than the data
requires).
"""

from __future__ import annotations

import numpy as np
import pytest

from hapticrig.analysis import stiffest
from hapticrig.analysis.region_limits import region_k_limit
from hapticrig.analysis.uncertainty import confident_k_max
from hapticrig.device import DeviceSpec
from hapticrig.envelope_export import export_region_envelope
from hapticrig.experiments.impulse_run import ImpulseRunOptions, run_with_impulses
from hapticrig.identify import identify, make_excitation_options

# Ceres fits on the host dominate: left out of the sanitizer run (.ci/sanitize).
pytestmark = pytest.mark.host_fit


def _b1(m, B, f0, n):
    return region_k_limit(m, B, f0, n, "B1")


def _identified(uri: str, duration_s: float, seed: int):
    true = DeviceSpec.parse(uri).model()
    eo = make_excitation_options(
        duration_s=duration_s, trials=2, force_noise_N=0.02, rest_s=0.2, seed=seed,
        breakaway_cycles=0,
    )  # fmt: skip
    fit = {"bootstrap": 30, **({"delay": true.td} if true.td else {})}
    model = identify(uri, objective="l2", excitation_options=eo, fit_options=fit).model("l2")
    return true, model


@pytest.mark.parametrize(
    ("uri", "seed"),
    [("sim://phantom", 4), ("sim://example", 6), ("sim://phantom?td=0.003", 3)],
)
def test_confident_limit_from_short_records_is_below_the_true_limit(uri: str, seed: int):
    true, model = _identified(uri, 3.0, seed)
    assert model.uncertainty["trials"] == 2
    best = stiffest(model, regions=("B1",), orders=(1, 2, 3), grid="paper").regions["B1"]
    B, f0, n = float(best.B), float(best.f0), int(best.n)
    lim = confident_k_max(_b1, model, B, f0, n, confidence=0.99)
    assert 0 < lim.K_confident <= _b1(true, B, f0, n)


def test_recommended_confident_gains_run_on_the_true_device_without_instability() -> None:
    true, model = _identified("sim://phantom", 3.0, 4)
    env = export_region_envelope(
        model,
        "B1",
        margin=1.0,
        orders=(2, 3),
        f0_edges_Hz=(50.0, 100.0),
        B_edges_Ns_per_m=(0.5, 1.5),
        confidence=0.99,
    )
    rec = env["recommended"]
    assert rec["probability"] == 0.99 and env["limit_basis"]["method"] == "confidence"
    # each cell's confident limit bounds the pointwise confident limit inside the cell
    rng = np.random.default_rng(2)
    for r in env["regions"]:
        (f_lo, f_hi), (b_lo, b_hi) = r["f0_Hz"], r["B_Ns_per_m"]
        for _ in range(15):
            f, b = rng.uniform(f_lo, f_hi), rng.uniform(b_lo, b_hi)
            point = confident_k_max(_b1, model, b, f, r["n"], confidence=0.99).K_confident
            assert point >= r["confident_limit_N_per_m"] * (1 - 1e-12), (r["name"], f, b)
    assert rec["K_N_per_m"] <= _b1(true, rec["B_Ns_per_m"], rec["f0_Hz"], rec["n"])
    run = run_with_impulses(
        "sim://phantom",
        rec["K_N_per_m"],
        rec["B_Ns_per_m"],
        rec["f0_Hz"],
        rec["n"],
        ImpulseRunOptions(duration_s=4.0, every_s=2.0),
    )
    assert not run.unstable, run.decay_ratios
    assert not run.limit_cycle, run.cycle_reasons


def test_confident_limit_from_10_s_records_is_within_15_percent_of_the_true_limit() -> None:
    true, model = _identified("sim://phantom", 10.0, 5)
    best = stiffest(model, regions=("B1",), orders=(2,), grid="paper").regions["B1"]
    B, f0, n = float(best.B), float(best.f0), int(best.n)
    lim = confident_k_max(_b1, model, B, f0, n, confidence=0.99)
    k_true = _b1(true, B, f0, n)
    assert 0.85 * k_true <= lim.K_confident <= k_true
