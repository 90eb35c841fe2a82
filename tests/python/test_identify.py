"""The identification from Python: report object, model file, CLI (hapticrig identify).

Physics checked: three short chirp trials on the simulated Phantom
(m = 94 g, b = 0.10 Ns/m, c = 0.11 N, sticking friction, 52.5 um encoder)
give m within 1 %, c within 3 % and b within 15 % per objective; the numbers
that leave Python (table, JSON, model file) are those of the fits.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hapticrig._core import FitOptions, IdentificationRecord, fit_record

from hapticrig import DeviceModel
from hapticrig.cli import main
from hapticrig.identify import (
    IdentificationReport,
    UnusableFit,
    identify,
    make_excitation_options,
)

TRUTH = {"m": 0.094, "b": 0.10, "c": 0.11}


@pytest.fixture(scope="module")
def report() -> IdentificationReport:
    eo = make_excitation_options(duration=4.0, trials=3, force_noise=0.005, rest=0.2)
    return identify("sim://phantom", objective="both", excitation_options=eo)


def test_both_objectives_recover_the_simulated_phantom(report: IdentificationReport) -> None:
    assert set(report.results) == {"l2", "l1"}
    for res in report.results.values():
        assert len(res.fits) == 3
        assert res.m.mean == pytest.approx(TRUTH["m"], rel=0.01)
        assert res.b.mean == pytest.approx(TRUTH["b"], rel=0.15)
        assert res.c.mean == pytest.approx(TRUTH["c"], rel=0.03)
        assert res.m.std > 0.0
        assert res.held_out_fit_percent > 99.0
        assert all(f.summary.usable for f in res.fits)


def test_table_and_json_carry_the_fitted_numbers(report: IdentificationReport) -> None:
    table = report.table()
    assert table.splitlines()[0].split()[:2] == ["Obj.", "m"]
    l2_row = next(line for line in table.splitlines() if line.startswith("l2"))
    assert float(l2_row.split()[1]) == pytest.approx(1e3 * report.results["l2"].m.mean, abs=0.01)
    data = report.to_json()
    for name in ("l2", "l1"):
        for p in ("m", "b", "c"):
            assert data[name][p]["mean"] == getattr(report.results[name], p).mean
            assert data[name][p]["std"] == getattr(report.results[name], p).std
    assert data["fit_seconds"] > 0.0
    json.dumps(data, allow_nan=False)  # standard JSON: NaN became null
    assert "assumes white residuals" in report.details()


def test_model_has_trial_sigmas_and_provenance(report: IdentificationReport, tmp_path) -> None:
    model = report.model("l1", name="phantom-test")
    assert isinstance(model, DeviceModel)
    assert model.m == report.results["l1"].m.mean
    assert model.m_std == report.results["l1"].m.std
    assert model.c_std == report.results["l1"].c.std
    assert model.delta == pytest.approx(52.5e-6)
    assert model.T == pytest.approx(0.001)
    prov = model.provenance
    assert prov["device"]["uri"] == "sim://phantom"
    assert prov["excitation"]["kind"] == "chirp"
    assert prov["fit"]["objective"] == "l1"
    assert "date" in prov
    path = tmp_path / "model.json"
    model.save(str(path))
    assert DeviceModel.load(str(path)).b == model.b


def test_fit_record_refuses_nan_with_its_index() -> None:
    t = np.arange(2000) * 1e-3
    x = np.round(0.01 * np.sin(2 * math.pi * 2 * t) / 52.5e-6) * 52.5e-6
    f = np.sin(2 * math.pi * 2 * t)
    x[100] = np.nan
    rec = IdentificationRecord(t, x, f, delta=52.5e-6)
    with pytest.raises(ValueError, match=r"record position_m\[100\] is nan"):
        fit_record(rec, FitOptions())


def test_unusable_objective_is_refused() -> None:
    with pytest.raises(ValueError, match='objective must be "l2", "l1" or "both"'):
        identify(objective="l3")
    assert issubclass(UnusableFit, ValueError)


def test_cli_json_and_model_file(tmp_path, capsys) -> None:
    out = tmp_path / "cal" / "sim" / "model.json"
    code = main(
        [
            "identify",
            "--trials",
            "2",
            "--duration",
            "3",
            "--objective",
            "l2",
            "--rest",
            "0.2",
            "--out",
            str(out),
            "--json",
        ]
    )
    assert code == 0
    data = json.loads(capsys.readouterr().out)
    assert set(data) >= {"l2", "fit_seconds"}
    assert data["l2"]["m"]["mean"] == pytest.approx(TRUTH["m"], rel=0.02)
    model = DeviceModel.load(str(out))
    assert model.name == "sim"
    assert model.m == data["l2"]["m"]["mean"]
    assert model.m_std == data["l2"]["m"]["std"]


def test_cli_reports_bad_input_as_error(capsys) -> None:
    code = main(["identify", "--trials", "0"])
    assert code == 2
    assert "trials must be >= 1, got 0" in capsys.readouterr().err
