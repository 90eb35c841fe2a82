"""The identification from Python: report object, model file, CLI (hapticrig identify).

Physics checked: three short chirp trials on the simulated Phantom
(m = 94 g, b = 0.10 Ns/m, c = 0.11 N, sticking friction, 52.5 um encoder)
give m within 1 %, c within 3 % and b within 15 % per objective; the numbers
that leave Python (table, JSON, model file) are those of the fits. Every
trial runs through the real-time loop and is logged; the record the fit used
is exactly the logged x_hat_m and force_command_N (read independently by
hapticrig.logfile.load), and leaving the position range stops the run with
zero force.

Structure (issue 14): on the rigid Phantom the selection keeps no element,
and the JSON and model file carry the structure and, per objective, the mean
and standard deviation of each element parameter; on a device with a
structural mode (90 Hz, zeta 0.05, handle ratio 0.35) fitted with the mode the
JSON gives its frequency within 5 % and mass ratio within 10 %, and the model
file carries them with their standard deviations.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hapticrig._core import (
    FitOptions,
    IdentificationRecord,
    fit_record,
    identification_record_from_log,
)

import hapticrig
from hapticrig import DeviceModel
from hapticrig.cli import main
from hapticrig.identify import (
    IdentificationReport,
    UnusableFit,
    identify,
    make_excitation_options,
)
from hapticrig.logfile import load

TRUTH = {"m": 0.094, "b": 0.10, "c": 0.11}


@pytest.fixture(scope="module")
def report(tmp_path_factory: pytest.TempPathFactory) -> IdentificationReport:
    eo = make_excitation_options(duration_s=4.0, trials=3, force_noise_N=0.005, rest_s=0.2)
    logs = tmp_path_factory.mktemp("identify") / "logs"
    return identify("sim://phantom", objective="both", excitation_options=eo, log_dir=logs)


def test_fit_records_are_the_logged_loop_records(report: IdentificationReport) -> None:
    assert [p.split("/")[-1] for p in report.log_paths] == [
        "trial_01.hrlog",
        "trial_02.hrlog",
        "trial_03.hrlog",
    ]
    assert report.excitation["loop"] == "real-time loop, lockstep clock"
    for path, rec in zip(report.log_paths, report.records, strict=True):
        log = load(path)
        assert log.corrupt.size == 0
        assert log.header["law"]["name"] == "excitation"
        assert log.summary is not None and log.summary["reason"] == "completed"
        r = log.records
        # 4 s of chirp, then the default 4 breakaway cycles of 0.8 s (stiction).
        assert r.size == len(rec) == 4000 + 4 * 800
        np.testing.assert_array_equal(rec.position, r["x_hat_m"])
        np.testing.assert_array_equal(rec.force, r["force_command_N"])
        np.testing.assert_array_equal(rec.time, (r["tick"] - r["tick"][0]) * 1e-3)
        again = identification_record_from_log(path)
        np.testing.assert_array_equal(again.force, rec.force)
        assert again.delta == rec.delta
    # The rests between trials are logged too, with zero force.
    rest = load(report.log_paths[0].replace("trial_01", "rest_01"))
    assert rest.records.size == 200
    assert np.all(rest.records["force_command_N"] == 0.0)


def test_leaving_the_position_range_stops_with_zero_force(tmp_path) -> None:
    eo = make_excitation_options(
        duration_s=2.0,
        trials=2,
        band_Hz=(0.5, 5.0),
        position_range_m=0.002,
        centring_stiffness_N_per_m=0.0,
    )
    with pytest.raises(RuntimeError, match=r"trial 1 left the position range ±0.002 m at t = "):
        identify("sim://phantom", excitation_options=eo, log_dir=tmp_path)
    log = load(tmp_path / "trial_01.hrlog")
    assert log.summary["excitation_law"]["left_range"] is True
    assert log.summary["force_zeroed"] is True
    assert log.records["force_command_N"][-1] == 0.0
    assert log.records.size < 2000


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
    # the device's serial (an envelope binds to it) and the package's one version
    assert prov["device"]["serial"].startswith("SIM-")
    assert prov["version"] == hapticrig.__version__
    path = tmp_path / "model.json"
    model.save(str(path))
    assert DeviceModel.load(str(path)).b == model.b


def test_rigid_phantom_keeps_no_element_and_says_why(report: IdentificationReport) -> None:
    assert report.structure == []
    assert report.selection is not None and report.selection.structure == "rigid"
    data = report.to_json()
    assert data["structure"] == []
    sel = data["structure_selection"]
    assert "held-out" in sel["criterion"]
    assert sel["excited_band_Hz"][1] > 200.0  # the default high band reaches 0.25/T
    assert any(r.startswith("dropped: mode over rigid") for r in sel["reasons"])
    for name in ("l2", "l1"):
        for key in ("mode_f_hz", "mode_zeta", "mode_mass_ratio", "amp_bw_hz", "c_static"):
            assert data[name][key] == {"mean": None, "std": None}
    model = report.model("l2")
    assert not model.has_elements and model.element_std == {}
    assert "structure: rigid" in report.structure_report()


def test_mode_device_json_and_model_file_carry_the_mode(tmp_path, capsys) -> None:
    out = tmp_path / "cal" / "moded" / "model.json"
    uri = "sim://phantom?mode_f_hz=90&mode_zeta=0.05&mode_mass_ratio=0.35"
    args = ["identify", "--device", uri, "--trials", "2", "--duration", "4", "--rest", "0.2"]
    code = main([*args, "--objective", "l2", "--structure", "mode", "--out", str(out), "--json"])
    assert code == 0
    data = json.loads(capsys.readouterr().out)
    assert data["structure"] == ["mode"]
    assert data["structure_selection"] is None  # given, not selected
    assert data["l2"]["mode_f_hz"]["mean"] == pytest.approx(90.0, rel=0.05)
    assert data["l2"]["mode_mass_ratio"]["mean"] == pytest.approx(0.35, rel=0.10)
    assert data["l2"]["amp_bw_hz"]["mean"] is None
    assert data["l2"]["m"]["mean"] == pytest.approx(TRUTH["m"], rel=0.01)
    model = DeviceModel.load(str(out))
    assert model.mode_f_hz == data["l2"]["mode_f_hz"]["mean"]
    assert model.mode_mass_ratio == data["l2"]["mode_mass_ratio"]["mean"]
    assert model.element_std["mode_f_hz"] == data["l2"]["mode_f_hz"]["std"]
    saved = json.loads(out.read_text())
    assert saved["mode_zeta_std"] == data["l2"]["mode_zeta"]["std"]
    assert saved["provenance"]["structure"]["elements"] == ["mode"]


def test_bad_structure_names_the_element(capsys) -> None:
    code = main(["identify", "--trials", "2", "--structure", "mode+bump"])
    assert code == 2
    assert 'unknown plant element "bump"' in capsys.readouterr().err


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
            "--structure",
            "rigid",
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
    # The logs default to a directory beside the model file.
    logs = sorted(p.name for p in (out.parent / "identify-logs").iterdir())
    assert logs == ["rest_01.hrlog", "trial_01.hrlog", "trial_02.hrlog"]


def test_cli_reports_a_stopped_run_and_keeps_its_log(tmp_path, capsys) -> None:
    logs = tmp_path / "logs"
    args = ["identify", "--trials", "2", "--duration", "2", "--band", "0.5", "5"]
    code = main([*args, "--position-range", "0.002", "--log-dir", str(logs)])
    assert code == 1
    err = capsys.readouterr().err
    assert "left the position range ±0.002 m" in err
    assert "the force was set to zero" in err
    assert load(logs / "trial_01.hrlog").summary["reason"] == "stop requested"


def test_cli_reports_bad_input_as_error(capsys) -> None:
    code = main(["identify", "--trials", "0"])
    assert code == 2
    assert "trials must be >= 1, got 0" in capsys.readouterr().err


def test_model_carries_the_covariance_of_the_mean_of_the_trials(
    report: IdentificationReport, tmp_path
) -> None:
    """The model's uncertainty block is (trial-to-trial sample covariance + mean per-fit
    covariance) / trials, with the trial estimates it came from, and survives the file."""
    model = report.model("l2")
    u = model.uncertainty
    assert u["parameters"] == ["m_kg", "b_Ns_per_m", "c_N"]
    est = np.array(u["trial_estimates"])
    assert est.shape == (3, 3)
    assert u["mean"] == pytest.approx([model.m, model.b, model.c])
    s_trials = np.cov(est, rowvar=False, ddof=1)
    assert np.array(u["covariance_trials"]) == pytest.approx(s_trials)
    cov = (s_trials + np.array(u["covariance_fits"])) / 3
    assert np.array(u["covariance"]) == pytest.approx(cov)
    assert u["std"] == pytest.approx(np.sqrt(np.diag(cov)).tolist())
    path = tmp_path / "model.json"
    model.save(str(path))
    assert DeviceModel.load(str(path)).uncertainty == u


def test_trial_hooks_run_around_one_session_and_the_watchdog_is_checked() -> None:
    # before_open runs before the device is opened, after_configure with its
    # description once configured; the loop's watchdog is the option's.
    calls: list[str] = []
    eo = make_excitation_options(duration_s=1.2, trials=2, rest_s=0.1, watchdog_s=0.5)
    assert eo.watchdog_s == 0.5
    rep = identify(
        "sim://phantom",
        objective="l2",
        excitation_options=eo,
        before_open=lambda: calls.append("open"),
        after_configure=lambda d: calls.append(f"configured {d['kind']} {d['period_s']}"),
    )
    assert calls == ["open", "configured sim 0.001"]  # one session for both trials
    assert len(rep.records) == 2
    with pytest.raises(
        ValueError, match="excitation watchdog_s must be positive and finite, got 0"
    ):
        make_excitation_options(watchdog_s=0.0)


def test_ctrl_c_during_a_fit_raises_keyboard_interrupt(report: IdentificationReport) -> None:
    # The fit runs in C++ without the GIL for seconds (minutes on a sanitizer
    # build); Ctrl-C must end it, not wait for it: the binding polls the
    # interpreter's signals after every Ceres iteration. Here SIGINT arrives
    # 50 ms into a structure selection that takes seconds.
    import os
    import signal
    import threading

    from hapticrig._core import select_structure

    from hapticrig.identify import make_fit_options

    timer = threading.Timer(0.05, os.kill, (os.getpid(), signal.SIGINT))
    timer.start()
    try:
        with pytest.raises(KeyboardInterrupt):
            select_structure(list(report.records), make_fit_options("l2"))
    finally:
        timer.cancel()
    # The binding is usable afterwards: the interrupt left no state behind.
    assert fit_record(report.records[0], make_fit_options("l2")).summary.usable
