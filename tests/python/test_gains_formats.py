"""``hapticrig export-gains --format chai3d|ros2|json``: the envelope for the frameworks.

Each test parses what was written (the C++ snippet with the C++ compiler and a regex,
the ROS 2 parameter file with PyYAML) and checks the numbers against the envelope.
"""

from __future__ import annotations

import math
import re
import shutil
import subprocess
from pathlib import Path

import pytest
import yaml

from hapticrig.cli import main
from hapticrig.envelope import check_gains, load_envelope
from hapticrig.gains_formats import framework_limits, ros2_parameters, write_gains

DEVICE = "sim://phantom?td=0.005"


def _export(tmp: Path, fmt: str) -> Path:
    out = tmp / {"json": "gains.json", "chai3d": "gains.h", "ros2": "gains.yaml"}[fmt]
    argv = ["export-gains", "--model", DEVICE, "--region", "B1", "--orders", "2"]
    assert main([*argv, "--format", fmt, "--out", str(out)]) == 0
    return out


@pytest.fixture(scope="module")
def files(tmp_path_factory) -> dict[str, Path]:
    tmp = tmp_path_factory.mktemp("formats")
    return {fmt: _export(tmp, fmt) for fmt in ("json", "chai3d", "ros2")}


@pytest.fixture(scope="module")
def envelope(files) -> dict:
    env = load_envelope(files["json"])
    # load_envelope keeps the recommended member export-gains wrote
    assert "recommended" in env
    return env


def test_json_format_is_the_envelope_the_loop_enforces(files, envelope) -> None:
    rec = envelope["recommended"]
    assert check_gains(envelope, rec["K_N_per_m"], rec["B_Ns_per_m"], rec["f0_Hz"], rec["n"]).inside


def test_limits_are_a_rectangle_inside_the_envelope_and_tight(envelope) -> None:
    """Every K <= K_max with every B <= B_max is allowed at the filter; K_max is the least
    limit over [0, B_max] (a little more stiffness is refused at some damping there)."""
    lim = framework_limits(envelope)
    assert lim.n == 2 and lim.f0_Hz == envelope["recommended"]["f0_Hz"]
    assert lim.B_max_Ns_per_m == envelope["recommended"]["B_Ns_per_m"]
    assert 0 < lim.K_max_N_per_m <= lim.recommended_K_N_per_m
    dampings = [lim.B_max_Ns_per_m * i / 50 for i in range(51)]
    for B in dampings:
        assert check_gains(envelope, lim.K_max_N_per_m, B, lim.f0_Hz, lim.n).inside, B
    refused = [
        B
        for B in dampings
        if not check_gains(envelope, lim.K_max_N_per_m * 1.001, B, lim.f0_Hz, lim.n).inside
    ]
    assert refused, "K_max is not the binding limit anywhere in [0, B_max]"


def _spec_value(text: str, member: str) -> float:
    m = re.search(rf"^m_specifications\.{member} = ([^;]+);", text, flags=re.M)
    assert m, f"no assignment to m_specifications.{member}"
    return float(m.group(1))


def test_chai3d_snippet_sets_stiffness_and_damping_and_states_the_filter(files, envelope) -> None:
    text = files["chai3d"].read_text()
    lim = framework_limits(envelope)
    # the numbers are written to round-trip exactly
    assert _spec_value(text, "m_maxLinearStiffness") == lim.K_max_N_per_m
    assert _spec_value(text, "m_maxLinearDamping") == lim.B_max_Ns_per_m
    comments = "\n".join(line for line in text.splitlines() if line.startswith("//"))
    assert f"{lim.n} first-order low-pass filters at f0 = {lim.f0_Hz:.6g} Hz" in comments
    assert "m_linearVelocityWindowSize" in comments  # CHAI3D's own filter differs
    assert envelope["model_hash"] in comments and "region B1" in comments


@pytest.mark.skipif(shutil.which("g++") is None, reason="needs a C++ compiler")
def test_chai3d_snippet_compiles_in_a_device_constructor(files, tmp_path) -> None:
    """Syntax check of the snippet as pasted into a device constructor. The struct below
    declares only the cHapticDeviceInfo members the snippet assigns (names and types as
    in CHAI3D 3.x) since CHAI3D itself is not installed; it checks the C++, not CHAI3D."""
    src = tmp_path / "device.cc"
    src.write_text(
        "namespace chai3d { struct cHapticDeviceInfo { double m_maxLinearForce = 0; "
        "double m_maxLinearStiffness = 0; double m_maxLinearDamping = 0; }; }\n"
        "class MyDevice { public: MyDevice() {\n"
        f'#include "{files["chai3d"]}"\n'
        "} chai3d::cHapticDeviceInfo m_specifications; };\n"
        "int main() { MyDevice d; return d.m_specifications.m_maxLinearStiffness > 0 ? 0 : 1; }\n"
    )
    exe = tmp_path / "device"
    subprocess.run(
        ["g++", "-std=c++17", "-Wall", "-Wextra", "-Werror", str(src), "-o", str(exe)], check=True
    )
    assert subprocess.run([str(exe)]).returncode == 0  # the stiffness it set is positive


def test_ros2_parameter_file_parses_and_holds_the_limits_and_regions(files, envelope) -> None:
    doc = yaml.safe_load(files["ros2"].read_text())
    params = doc["/**"]["ros__parameters"]
    lim = framework_limits(envelope)
    x = params["joint_limits"]["x"]
    max_force = envelope["device_model"]["max_force_N"]
    assert x == {"has_effort_limits": max_force > 0, "max_effort": max_force}
    e = params["hapticrig"]["envelope"]
    assert e["max_stiffness_N_per_m"] == lim.K_max_N_per_m
    assert e["max_damping_Ns_per_m"] == lim.B_max_Ns_per_m
    assert e["filter_order"] == lim.n and e["filter_cutoff_Hz"] == lim.f0_Hz
    assert e["sample_period_s"] == envelope["device_model"]["T_s"]
    assert e["delay_s"] == 0.005
    assert e["model_hash"] == envelope["model_hash"]
    regions = envelope["regions"]
    r = e["regions"]
    assert r["n"] == [g["n"] for g in regions]
    assert r["f0_min_Hz"] == [g["f0_Hz"][0] for g in regions]
    assert r["B_max_Ns_per_m"] == [g["B_Ns_per_m"][1] for g in regions]
    assert r["K_max_N_per_m"] == [g["K_N_per_m"][1] for g in regions]

    # ROS parameters hold scalars and arrays of one scalar type, never a list of maps
    def check(node, where):
        if isinstance(node, dict):
            for k, v in node.items():
                check(v, f"{where}.{k}")
        elif isinstance(node, list):
            assert len({type(v) for v in node}) <= 1 and not any(
                isinstance(v, dict | list) for v in node
            ), where
        else:
            assert isinstance(node, bool | int | float | str), where
            assert not (isinstance(node, float) and not math.isfinite(node)), where

    check(params, "ros__parameters")


def test_framework_formats_refuse_what_they_cannot_write(envelope, tmp_path) -> None:
    bare = {k: v for k, v in envelope.items() if k != "recommended"}
    with pytest.raises(ValueError, match="no 'recommended' gains; build it with `hapticrig"):
        write_gains(bare, tmp_path / "g.h", "chai3d")
    with pytest.raises(ValueError, match="gains format 'urdf' is not one of json, chai3d, ros2"):
        write_gains(envelope, tmp_path / "g", "urdf")
    with pytest.raises(ValueError, match="joint name 'a: b' must be a plain YAML key"):
        ros2_parameters(envelope, joint="a: b")
    # a damping range that does not reach down to B = 0 at the filter: no rectangle
    holes = dict(envelope, regions=[r for r in envelope["regions"] if r["B_Ns_per_m"][0] > 0])
    holes["recommended"] = dict(envelope["recommended"])
    with pytest.raises(ValueError, match=r"B = 0 Ns/m at n = 2, f0 = .* is outside the envelope"):
        framework_limits(holes)


def test_export_gains_refuses_an_unknown_format(capsys) -> None:
    with pytest.raises(SystemExit):
        main(["export-gains", "--model", "phantom", "--format", "urdf", "--out", "x"])
    assert "invalid choice: 'urdf' (choose from json, chai3d, ros2)" in capsys.readouterr().err
