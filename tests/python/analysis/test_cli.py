"""The classify, limits and plot-regions sub-commands."""

from __future__ import annotations

import argparse
import json

import pytest

from hapticrig.commands import analysis


def run(argv, capsys):
    parser = argparse.ArgumentParser(prog="hapticrig")
    sub = parser.add_subparsers(dest="command")
    analysis.register(sub)
    args = parser.parse_args(argv)
    code = args.func(args)
    return code, capsys.readouterr().out


def test_classify_json_has_the_documented_keys(capsys):
    code, out = run(
        [
            "classify",
            "--device",
            "example",
            "--K",
            "1000",
            "--B",
            "5.26",
            "--f0",
            "50",
            "--n",
            "3",
            "--json",
        ],
        capsys,
    )
    d = json.loads(out)
    assert code == 0
    assert d["stability_region"] == "B" and d["quantization_region"] == 1
    for key in (
        "sampled_data_passive",
        "uncoupled_stable",
        "quantization_error_passive",
        "no_malicious_limit_cycles",
        "no_uncoupled_limit_cycles",
    ):
        assert isinstance(d[key], bool)
    assert d["baf_sum"] < 0 and d["l1_norm"] > 0 and d["gain_margin"] > 1


def test_classify_table_output(capsys):
    code, out = run(
        ["classify", "--device", "phantom", "--K", "300", "--B", "0.2", "--f0", "30", "--n", "1"],
        capsys,
    )
    assert code == 0 and "stability_region" in out and "quantization_region" in out


def test_batch_csv_and_jsonl_keep_order(tmp_path, capsys):
    csv_file = tmp_path / "sweep.csv"
    csv_file.write_text(
        "m,b,c,delta,T,td,K,B,f0,n\n"
        "0.25,0.5,0.1,5e-5,1e-3,3e-3,100,0,,0\n"
        "0.25,0.5,0.1,5e-5,1e-3,3e-3,1000,5.26,50,3\n"
        "0.25,0.5,0.1,5e-5,1e-3,3e-3,6000,0,,0\n"
    )
    code, out = run(["classify", "--batch", str(csv_file)], capsys)
    rows = [json.loads(line) for line in out.splitlines()]
    assert code == 0 and [r["K"] for r in rows] == [100.0, 1000.0, 6000.0]
    assert [r["stability_region"] for r in rows] == ["A", "B", "C"]
    jl = tmp_path / "sweep.jsonl"
    jl.write_text("\n".join(json.dumps({"K": k, "B": 1.0, "f0": 40.0, "n": 2}) for k in (10, 20)))
    code, out = run(["classify", "--device", "example", "--batch", str(jl)], capsys)
    assert [json.loads(line)["K"] for line in out.splitlines()] == [10.0, 20.0]


@pytest.mark.parametrize(
    ("row", "message"),
    [
        ("-0.25,0.5,0.1,5e-5,1e-3,3e-3,100,0,,0", "row 1: mass m must be positive"),
        ("0.25,0.5,0.1,5e-5,0,3e-3,100,0,,0", "row 1: sample period T must be positive"),
        ("0.25,0.5,0.1,5e-5,1e-3,2.5e-3,100,0,,0", "not a whole number of samples"),
        ("0.25,0.5,0.1,5e-5,1e-3,3e-3,nan,0,,0", "virtual stiffness K must be a finite number"),
        ("0.25,0.5,0.1,5e-5,1e-3,3e-3,100,1,50,-1", "filter order n must be an integer >= 0"),
        ("0.25,0.5,0.1,5e-5,1e-3,3e-3,100,1,-5,1", "cut-off frequency f0 must be positive"),
    ],
)
def test_batch_errors_name_the_row_and_value(tmp_path, capsys, row, message):
    f = tmp_path / "bad.csv"
    f.write_text("m,b,c,delta,T,td,K,B,f0,n\n" + row + "\n")
    with pytest.raises(ValueError, match=message):
        run(["classify", "--batch", str(f)], capsys)


def test_limits_paper_grid_json(capsys):
    code, out = run(["limits", "--device", "example", "--grid", "paper", "--json"], capsys)
    d = json.loads(out)
    assert code == 0 and d["elapsed_s"] > 0
    b2 = d["regions"]["B2"]
    assert set(b2) >= {"K_max", "B", "w0", "n"}
    assert b2["K_max"] == pytest.approx(1892.0, rel=5e-3) and b2["n"] == 4


def test_limits_orders_and_regions_parsing(capsys):
    code, out = run(
        ["limits", "--device", "example", "--grid", "paper", "--regions", "B1", "--orders", "2-3"],
        capsys,
    )
    assert code == 0 and "B1" in out and "A1" not in out
    with pytest.raises(ValueError, match="--orders must"):
        run(["limits", "--orders", "x", "--grid", "paper"], capsys)


def test_plot_regions_writes_png(tmp_path, capsys):
    out_file = tmp_path / "kb.png"
    code, out = run(
        [
            "plot-regions",
            "--device",
            "phantom",
            "--f0",
            "30",
            "--n",
            "1",
            "--points",
            "4",
            "--out",
            str(out_file),
        ],
        capsys,
    )
    assert code == 0 and out_file.read_bytes()[:4] == b"\x89PNG"


def test_help_shows_examples(capsys):
    parser = argparse.ArgumentParser(prog="hapticrig")
    sub = parser.add_subparsers(dest="command")
    analysis.register(sub)
    for cmd in ("classify", "limits", "plot-regions"):
        with pytest.raises(SystemExit):
            parser.parse_args([cmd, "--help"])
        assert "examples:" in capsys.readouterr().out


def test_limits_box_errors_name_the_value_and_the_fix(capsys):
    # The certified search covers B >= 0 and cut-offs up to Nyquist (500 Hz at T = 1 ms).
    with pytest.raises(ValueError, match=r"f0_range reaches 600 Hz, above the Nyquist .* 500 Hz"):
        run(["limits", "--device", "example", "--f0-range", "10", "600"], capsys)
    with pytest.raises(ValueError, match=r"B_range must start at B >= 0 .* got -1.0 Ns/m"):
        run(["limits", "--device", "example", "--B-range", "-1", "5"], capsys)


def test_limits_json_reports_the_certified_gap(capsys):
    # A small box: the gap is proven and reported; grid answers carry a gap of 0.
    code, out = run(
        ["limits", "--device", "example", "--regions", "A1", "--orders", "1", "--B-range", "0",
         "1", "--f0-range", "200", "500", "--json"],
        capsys,
    )  # fmt: skip
    a1 = json.loads(out)["regions"]["A1"]
    assert code == 0 and 0.0 <= a1["certified_gap"] <= 0.02 and a1["K_max"] > 190.0
    code, out = run(["limits", "--device", "example", "--grid", "paper", "--json"], capsys)
    assert all(r["certified_gap"] == 0.0 for r in json.loads(out)["regions"].values())
