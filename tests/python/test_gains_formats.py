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
    """json and ros2 through the command line (each export takes seconds), chai3d from
    the json envelope (the export is deterministic, so the numbers are the same)."""
    tmp = tmp_path_factory.mktemp("formats")
    out = {fmt: _export(tmp, fmt) for fmt in ("json", "ros2")}
    out["chai3d"] = write_gains(load_envelope(out["json"]), tmp / "gains.h", "chai3d")
    return out


@pytest.fixture(scope="module")
def envelope(files) -> dict:
    env = load_envelope(files["json"])
    # load_envelope keeps the recommended member export-gains wrote
    assert "recommended" in env
    return env


def test_json_format_is_the_envelope_the_loop_enforces(files, envelope) -> None:
    rec = envelope["recommended"]
    assert check_gains(envelope, rec["K_N_per_m"], rec["B_Ns_per_m"], rec["f0_Hz"], rec["n"]).inside


def test_maxima_are_the_envelope_limit_at_the_recommended_damping_and_filter(envelope) -> None:
    """K_max at B_max (the recommended gains) is inside the envelope and 0.1 % more is
    refused; each damping band of the filter allows its own stiffness and no more; and
    B1 allows less stiffness at low damping than at B_max, which is why the bands are
    listed beside the maxima."""
    lim = framework_limits(envelope)
    rec = envelope["recommended"]
    assert (lim.n, lim.f0_Hz, lim.B_max_Ns_per_m) == (2, rec["f0_Hz"], rec["B_Ns_per_m"])
    assert lim.K_max_N_per_m == rec["K_N_per_m"] > 0
    assert check_gains(envelope, lim.K_max_N_per_m, lim.B_max_Ns_per_m, lim.f0_Hz, 2).inside
    assert not check_gains(
        envelope, 1.001 * lim.K_max_N_per_m, lim.B_max_Ns_per_m, lim.f0_Hz, 2
    ).inside
    assert lim.bands and all(lo <= hi for lo, hi, _ in lim.bands)
    for lo, hi, _ in lim.bands:
        mid = 0.5 * (lo + hi)
        k = max(kk for a, b, kk in lim.bands if a <= mid <= b)  # the most permissive decides
        assert check_gains(envelope, k, mid, lim.f0_Hz, 2).inside
        assert not check_gains(envelope, 1.001 * k + 1e-9, mid, lim.f0_Hz, 2).inside
    low = [k for lo, hi, k in lim.bands if hi <= 1.0]
    assert low and max(low) < lim.K_max_N_per_m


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
    bands = re.findall(r"^//   \[(\S+), (\S+)\] -> (\S+)$", comments, flags=re.M)
    assert [tuple(map(float, b)) for b in bands] == [
        tuple(float(f"{x:.6g}") for x in b) for b in lim.bands
    ]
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
    assert list(zip(*e["bands"].values(), strict=True)) == list(lim.bands)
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
    # recommended gains the envelope does not hold (edited by hand): refused, naming them
    wrong = dict(envelope, recommended=dict(envelope["recommended"], n=7))
    with pytest.raises(ValueError, match=r"the recommended gains \(B = .* n = 7\) are outside"):
        framework_limits(wrong)


def test_without_format_the_out_suffix_names_it(tmp_path, files) -> None:
    """No --format: .h is the CHAI3D snippet, .yaml the ROS 2 file, anything else the
    json envelope (the same bytes --format writes)."""
    argv = ["export-gains", "--model", DEVICE, "--region", "B1", "--orders", "2"]
    stamp = re.compile(r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\dZ")  # the export's creation time
    for name, fmt in (("g.h", "chai3d"), ("g.yaml", "ros2"), ("g.envelope", "json")):
        assert main([*argv, "--out", str(tmp_path / name)]) == 0
        got = stamp.sub("T", (tmp_path / name).read_text())
        if fmt != "chai3d":
            assert got == stamp.sub("T", files[fmt].read_text()), name
        else:
            assert "m_maxLinearStiffness" in got


def test_export_gains_refuses_an_unknown_format(capsys) -> None:
    with pytest.raises(SystemExit):
        main(["export-gains", "--model", "phantom", "--format", "urdf", "--out", "x"])
    err = capsys.readouterr().err.replace("'", "")
    assert "--format: invalid choice: urdf (choose from json, chai3d, ros2)" in err
