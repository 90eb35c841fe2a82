"""The safe-gains envelope: limits built from the analysis' uncoupled stability
boundary (Eq. 22), checks that name the exceeded limit, and a tamper-proof model
binding."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

from hapticrig.analysis import uncoupled_k_max
from hapticrig.envelope import (
    EnvelopeError,
    build_envelope,
    check_gains,
    load_envelope,
    model_hash,
    save_envelope,
)
from hapticrig.model import load_model


@pytest.fixture(scope="module")
def envelope_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    model = load_model("phantom")
    env = build_envelope(
        model,
        [(2, (80.0, 120.0), (0.4, 0.6)), (1, (50.0, 100.0), (0.0, 0.5))],
        k_max=uncoupled_k_max,
        margin=0.8,
    )
    path = tmp_path_factory.mktemp("env") / "gains.json"
    save_envelope(env, path)
    return path


def test_region_limit_is_the_margin_times_the_smallest_predicted_k_max(
    envelope_file: Path,
) -> None:
    env = load_envelope(envelope_file)
    model = load_model("phantom")
    region = env["regions"][0]
    corners = [uncoupled_k_max(model, B, f0, 2) for f0 in (80.0, 120.0) for B in (0.4, 0.6)]
    assert region["stability_limit_N_per_m"] <= min(corners) + 1e-9
    assert region["K_N_per_m"][1] == pytest.approx(0.8 * region["stability_limit_N_per_m"])
    assert len(region["predictions"]) == 9
    assert env["provenance"]["method"] == "hapticrig.analysis.stability.uncoupled_k_max"


def test_gains_inside_pass_and_each_exceeded_limit_is_named(envelope_file: Path) -> None:
    env = load_envelope(envelope_file)
    region = env["regions"][0]
    k_allowed = region["K_N_per_m"][1]
    ok = check_gains(env, 0.9 * k_allowed, 0.5, 100.0, 2)
    assert ok.inside and ok.violations == [] and ok.region == region["name"]

    k = 1.3 * region["stability_limit_N_per_m"]
    bad = check_gains(env, k, 0.5, 100.0, 2)
    assert not bad.inside
    assert bad.violations[0].startswith(
        f"K = {k:.6g} N/m exceeds the envelope's limit {k_allowed:.6g} N/m for region "
    )
    assert "margin 0.8 x predicted uncoupled stability (Eq. 22) limit" in bad.violations[0]

    assert check_gains(env, 100.0, 2.0, 100.0, 2).violations == [
        "B = 2 Ns/m is outside the envelope for n = 2, f0 = 100 Hz: allowed B in [0.4, 0.6] Ns/m"
    ]
    assert check_gains(env, 100.0, 0.5, 300.0, 2).violations == [
        "f0 = 300 Hz is outside the envelope for n = 2: allowed f0 in [80, 120] Hz"
    ]
    assert check_gains(env, 100.0, 0.5, 100.0, 4).violations == [
        "n = 4 is outside the envelope: it allows n in [1, 2]"
    ]


def test_envelope_for_another_model_is_a_violation_naming_the_fields(
    envelope_file: Path,
) -> None:
    env = load_envelope(envelope_file)
    other = load_model("phantom").to_dict()
    other["td_s"] = 0.005
    check = check_gains(env, 100.0, 0.5, 100.0, 2, device_model=other)
    assert not check.inside
    assert check.violations[0].endswith(": td_s 0 vs 0.005 (envelope vs device)")
    assert model_hash(other) != env["model_hash"]
    same = check_gains(env, 100.0, 0.5, 100.0, 2, device_model=load_model("phantom"))
    assert same.inside


def test_edited_or_malformed_files_are_rejected_naming_the_problem(
    envelope_file: Path, tmp_path: Path
) -> None:
    data = json.loads(envelope_file.read_text())
    data["device_model"]["m_kg"] = 0.5  # someone edits the model but not the hash
    edited = tmp_path / "edited.json"
    edited.write_text(json.dumps(data))
    with pytest.raises(EnvelopeError, match="does not match its device_model"):
        load_envelope(edited)
    data = json.loads(envelope_file.read_text())
    data["regions"][0]["K_N_per_m"] = [500.0, 100.0]
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(data))
    with pytest.raises(EnvelopeError, match=r"regions\[0\]: 'K_N_per_m' must be \[low, high\]"):
        load_envelope(bad)
    data["schema"] = "other/1"
    bad.write_text(json.dumps(data))
    with pytest.raises(
        EnvelopeError,
        match=r"schema must be 'hapticrig.gains_envelope/2' \(or the older "
        r"'hapticrig.gains_envelope/1'\), got 'other/1'",
    ):
        load_envelope(bad)


@pytest.mark.parametrize(
    ("cell", "k_max", "message"),
    [
        ((1, (0.0, 100.0), (0.0, 0.5)), uncoupled_k_max, "0 < low <= high [Hz]"),
        ((1, (50.0, 100.0), (-0.1, 0.5)), uncoupled_k_max, "0 <= low <= high [Ns/m]"),
        ((1, (50.0, float("inf")), (0.0, 0.5)), uncoupled_k_max, "must be finite"),
        ((1, (50.0, 100.0), (0.0, 0.5)), lambda *_: float("inf"), "finite stiffness limit"),
    ],
)
def test_build_refuses_cells_the_loader_would_refuse(cell, k_max, message: str) -> None:
    """An envelope written by build_envelope always loads: a cell with a cut-off <= 0,
    negative damping or an unbounded prediction is refused when building."""
    with pytest.raises(ValueError, match=re.escape(message)):
        build_envelope(load_model("phantom"), [cell], k_max=k_max)


def _identified(tmp_path: Path, serial: str, m_kg: float = 0.1) -> Path:
    # A model as `hapticrig identify` writes it: its provenance names the device.
    data = load_model("phantom").to_dict()
    data.update(name="identified", m_kg=m_kg)
    data["provenance"] = {"tool": "hapticrig identify", "device": {"serial": serial}}
    path = tmp_path / f"model-{serial}-{m_kg}.json"
    path.write_text(json.dumps(data))
    return path


def test_envelope_binds_to_the_identified_devices_serial_and_model_file(tmp_path: Path) -> None:
    # identify -> export-gains -> run --gains: the envelope names the serial of
    # the device the model was identified on and the hash of the model file;
    # the device's own model is never consulted (a rig has none, a simulated
    # device does not tell), so a simulated device is bound like a rig.
    from hapticrig.envelope import check_device, model_file_hash

    model_path = _identified(tmp_path, "SIM-0123456789abcdef")
    model = load_model(str(model_path))
    env = build_envelope(
        model, [(1, (50.0, 100.0), (0.0, 0.5))], k_max=uncoupled_k_max, model_file=model_path
    )
    path = tmp_path / "gains.json"
    save_envelope(env, path)
    env = load_envelope(path)
    assert env["device_serial"] == "SIM-0123456789abcdef"
    assert env["model_file"] == {"path": str(model_path), "hash": model_file_hash(model_path)}
    same = {"uri": "sim://phantom", "serial": "SIM-0123456789abcdef"}
    assert check_device(env, same) == []
    assert check_device(env, same, model=model_path) == []
    other = {"uri": "sim://phantom?m=0.2", "serial": "SIM-fedcba9876543210"}
    (why,) = check_device(env, other)
    assert why == (
        "the envelope is for the device with serial 'SIM-0123456789abcdef', not the "
        "connected device sim://phantom?m=0.2 (serial 'SIM-fedcba9876543210')"
    )
    reidentified = _identified(tmp_path, "SIM-0123456789abcdef", m_kg=0.12)
    (why,) = check_device(env, same, model=reidentified)
    assert f"exported from model file '{model_path}'" in why
    assert "is another file or was re-identified: export the gains again" in why
    (why,) = check_device(env, same, model=load_model(str(reidentified)))
    assert "m_kg 0.1 vs 0.12 (envelope vs device)" in why


def test_a_malformed_model_file_binding_is_named(tmp_path: Path) -> None:
    env = build_envelope(
        load_model("phantom"), [(1, (50.0, 100.0), (0.0, 0.5))], k_max=uncoupled_k_max
    )
    env["model_file"] = {"path": "m.json", "hash": "md5:00"}
    path = tmp_path / "gains.json"
    save_envelope(env, path)
    with pytest.raises(EnvelopeError, match=r"'model_file' must be \{\"path\": str"):
        load_envelope(path)


# -- schema /2: limit basis and certified cells (issue #13) -------------------------------
def _b1(m, B, f0, n):
    from hapticrig.analysis.region_limits import region_k_limit

    return region_k_limit(m, B, f0, n, "B1")


@pytest.fixture(scope="module")
def b1_envelope() -> dict:
    model = load_model("phantom")
    cells = [
        (1, (30.0, 50.0), (0.0, 0.5)),
        (2, (50.0, 100.0), (0.5, 1.0)),
        (2, (50.0, 100.0), (1.0, 2.0)),
        (3, (20.0, 30.0), (1.0, 2.0)),
    ]
    return build_envelope(model, cells, k_max=_b1, margin=0.8)


def test_every_cell_limit_bounds_the_exact_limit_everywhere_in_the_cell(b1_envelope) -> None:
    """Hunt: the exact B1 limit at 200 random points and on a 9 x 9 grid of each cell is
    never below the cell's certified limit; a monotone cell is monotone in the recorded
    directions on that grid (the proof of its corner bound)."""
    model = load_model("phantom")
    rng = np.random.default_rng(5)
    for r in b1_envelope["regions"]:
        (f_lo, f_hi), (b_lo, b_hi) = r["f0_Hz"], r["B_Ns_per_m"]
        pts = [(rng.uniform(f_lo, f_hi), rng.uniform(b_lo, b_hi)) for _ in range(200)]
        fs, bs = np.linspace(f_lo, f_hi, 9), np.linspace(b_lo, b_hi, 9)
        grid = np.array([[_b1(model, b, f, r["n"]) for b in bs] for f in fs])
        worst = min(min(_b1(model, b, f, r["n"]) for f, b in pts), float(grid.min()))
        assert worst >= r["stability_limit_N_per_m"] * (1 - 1e-12), r["name"]
        cert = r["certification"]
        if cert["method"] == "monotone":
            for axis, key in ((1, "B"), (0, "f0")):
                d = np.diff(grid, axis=axis)
                if cert[key] == "increasing":
                    assert np.all(d >= -1e-9 * grid.max()), (r["name"], key)
                elif cert[key] == "decreasing":
                    assert np.all(d <= 1e-9 * grid.max()), (r["name"], key)
        else:
            # refined to the target 2 %, or out of evaluations with the tolerance reached
            assert cert["method"] == "refined"
            if cert["converged"]:
                assert cert["tolerance_rel"] <= 0.02 + 1e-12
            else:
                assert cert["evaluations"] + 5 > cert["max_evaluations"] - 5 * cert["boxes"]
            assert r["stability_limit_N_per_m"] == pytest.approx(
                (1 - cert["tolerance_rel"]) * cert["sampled_min_N_per_m"]
            )
    assert {r["certification"]["method"] for r in b1_envelope["regions"]} == {
        "monotone",
        "refined",
    }


def test_v2_file_records_its_basis_and_edits_above_it_are_refused(
    b1_envelope, tmp_path: Path
) -> None:
    path = tmp_path / "gains.json"
    save_envelope(b1_envelope, path)
    env = load_envelope(path)
    assert env["schema"] == "hapticrig.gains_envelope/2"
    assert env["limit_basis"] == {"method": "margin", "margin": 0.8}
    data = json.loads(path.read_text())
    data["regions"][1]["K_N_per_m"][1] = 0.9 * data["regions"][1]["stability_limit_N_per_m"]
    path.write_text(json.dumps(data))
    with pytest.raises(
        EnvelopeError, match=r"regions\[1\]: 'K_N_per_m' allows up to .* above margin 0.8 x"
    ):
        load_envelope(path)
    data = json.loads(json.dumps(b1_envelope))
    del data["regions"][0]["certification"]
    path.write_text(json.dumps(data))
    with pytest.raises(EnvelopeError, match=r"regions\[0\]: 'certification' must be an object"):
        load_envelope(path)
    data = json.loads(json.dumps(b1_envelope))
    data["limit_basis"] = {"method": "confidence", "confidence": 1.0, "margin": 1.0}
    path.write_text(json.dumps(data))
    with pytest.raises(
        EnvelopeError, match=r"'confidence' must be a probability in \(0, 1\), got 1.0"
    ):
        load_envelope(path)
    data["limit_basis"] = {
        "method": "confidence",
        "confidence": 0.99,
        "margin": 1.0,
        "uncertainty_method": "ellipsoid",
    }
    path.write_text(json.dumps(data))
    with pytest.raises(
        EnvelopeError, match=r"regions\[0\]: 'confident_limit_N_per_m' must be a finite"
    ):
        load_envelope(path)
    data = json.loads(json.dumps(b1_envelope))
    data["limit_basis"]["method"] = "hope"
    path.write_text(json.dumps(data))
    with pytest.raises(
        EnvelopeError,
        match=r"'limit_basis' must be an object with 'method' one of "
        r"\['margin', 'confidence'\], got 'hope'",
    ):
        load_envelope(path)
