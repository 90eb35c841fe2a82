"""Any law on hid://, end to end: the wall, an LTI law and rig/scenes/hid-wall.toml
on the emulated hidraw rig.

Run by ctest (tests/cpp/loop/CMakeLists.txt) under umockdev-wrapper: the Python
loop API (``hapticrig.loop.run_law``, ``hapticrig run --law``) drives the C++
real-time loop of ``hapticrig._core`` on ``hid://1209:4852/EMU0001`` through the
real hidapi and the kernel hidraw interface, which umockdev plays against the
emulated rig (tests/cpp/transport/emulated_hid_rig.h: the reference firmware
logic in lockstep on the simulator's Plant), put on the testbed in this process
by the ctypes library ``hr_emulated_rig_c`` (``HAPTICRIG_EMULATED_RIG_LIB``).
The rig reports on each command, so the loop runs on the device clock.

Physics checked: the handle starts 2 mm inside a unilateral wall of K = 400 N/m
(the wall occupies x > 0): the wall pushes it out with -K x (0.8 N at the start)
and never pulls once it is out; an LTI law Q(z) = K + B (1 - z^-1) / T (a
spring-damper written as num/den) pulls the handle from 2 mm back to rest at 0;
each law's force is the law's own output on the positions the rig reported.
Every run is logged with the same header and safety monitor as on sim://.
"""

from __future__ import annotations

import io
import json
import sys
from pathlib import Path

import numpy as np
import pytest

from hapticrig import logfile
from hapticrig.cli import main
from hapticrig.control import LtiLaw, VirtualWall
from hapticrig.experiments.trials import TrialSettings, trial_settings
from hapticrig.loop import LoopOptions, run_law
from hapticrig.scene import load_scene
from hapticrig.scene_run import run_scene

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "transport"))
from emulated_rig_ctypes import EmulatedRig  # noqa: E402

ROOT = Path(__file__).resolve().parents[3]
URI = "hid://1209:4852/EMU0001"
# The plant behind the rig: 40000 counts/m (Δ = 25 µm), 1 kHz reports, 8 N actuator.
MODEL = {
    "schema": "hapticrig.device_model/1",
    "name": "emulated-rig",
    "description": "plant behind the emulated hidraw rig (tests/cpp/loop/hid_laws.py)",
    "m_kg": 0.1,
    "b_Ns_per_m": 0.1,
    "c_N": 0.0,
    "delta_m": 2.5e-5,
    "T_s": 0.001,
    "td_s": 0.002,
    "max_force_N": 8.0,
}
X0 = 0.002  # the handle starts 2 mm in (80 counts)
K = 400.0


@pytest.fixture()
def rig(tmp_path: Path):
    path = tmp_path / "emulated-rig.json"
    path.write_text(json.dumps(MODEL))
    r = EmulatedRig(str(path), X0)
    yield r, path
    r.close()


def options(duration_s: float) -> LoopOptions:
    # Host stalls on this shared machine can last 100s of ms: a lenient watchdog.
    return LoopOptions(duration_s=duration_s, clock="device", watchdog_s=5.0)


def test_wall_on_hid_pushes_out_and_never_pulls_as_on_sim(rig, tmp_path: Path) -> None:
    r, model_path = rig
    law = VirtualWall(K=K, B=0.5, f0=50.0, n=1, T=0.001, wall_position=0.0)
    r.create()
    log = tmp_path / "wall.hrlog"
    hid = run_law(URI, law, options(1.0), log_path=log, before_run=r.start)
    assert hid.summary.completed, hid.summary.message
    assert hid.device["kind"] == "hid" and r.descriptions[0]["kind"] == "hid"
    lf = logfile.load(log)
    assert lf.header["law"]["name"] == "wall" and lf.header["loop"]["clock"] == "device"
    assert lf.header["loop"]["safety"]["enabled"] is True
    assert lf.header["loop"]["safety"]["max_force_N"] == pytest.approx(8.0)  # the rig's limit
    assert lf.summary["reason"] == "completed"
    assert lf.summary["samples"] + lf.summary["overruns"] >= 1000  # every report: read or lost
    rec = lf.records[(lf.records["flags"] & 0b11) == 0]  # the ticks that read a report
    f = rec["force_command_N"]
    x = rec["x_hat_m"]
    assert x[0] == pytest.approx(X0) and f[0] < -K * X0  # the spring, and the damper moving out
    assert np.all(f <= 0.0)  # pushes out, never pulls
    assert np.all(f[x <= 0.0] == 0.0) and x[-1] < 0.0  # out of the wall: no force
    # The force is the law's own on the positions it read (the same C++ law as on sim://).
    twin = VirtualWall(K=K, B=0.5, f0=50.0, n=1, T=0.001, wall_position=0.0)
    np.testing.assert_array_equal(rec["force_law_N"], [twin.update(v) for v in x])


def test_run_cli_renders_the_wall_and_an_lti_law_on_hid(
    rig, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    from hapticrig.commands import run as run_command

    r, _ = rig
    guard = run_command.envelope_guard

    def start_rig_then_guard(gains, spec, **kwargs):  # the rig starts once the host opened it
        check = guard(gains, spec, **kwargs)
        return lambda description: {**r.start(description), **check(description)}

    monkeypatch.setattr(run_command, "envelope_guard", start_rig_then_guard)
    common = ["--device", URI, "--clock", "device", "--watchdog", "5", "--duration", "1"]

    r.create()
    wall_log = tmp_path / "wall.hrlog"
    argv = ["run", "--law", "wall", "--K", f"{K}", "--B", "0.5", "--f0", "50", "--n", "1"]
    assert main([*argv, *common, "--log", str(wall_log)]) == 0
    assert f"law: wall K=400 N/m B=0.5 Ns/m f0=50 Hz n=1 wall at 0 m on {URI}" in (
        capsys.readouterr().out
    )
    wall = logfile.load(wall_log)
    assert wall.header["device"]["kind"] == "hid" and wall.summary["reason"] == "completed"
    assert wall.records["x_hat_m"][0] == pytest.approx(X0)
    assert np.all(wall.records["force_command_N"] <= 0.0)

    # Q(z) = 100 + 2 (1 - z^-1) / T: a spring-damper as an LTI law (damping ratio 0.33 with
    # the plant's) pulls the handle from 2 mm to rest at 0 within the second.
    lti_file = tmp_path / "law.json"
    lti_file.write_text(json.dumps({"num": [2100.0, -2000.0], "den": [1.0]}))
    r.create()
    lti_log = tmp_path / "lti.hrlog"
    assert main(["run", "--law", f"lti:{lti_file}", *common, "--log", str(lti_log)]) == 0
    lti = logfile.load(lti_log)
    assert lti.header["law"]["name"] == "lti" and lti.summary["reason"] == "completed"
    assert lti.header["loop"]["safety"]["enabled"] is True
    rec = lti.records[(lti.records["flags"] & 0b11) == 0]
    x = rec["x_hat_m"]
    assert x[0] == pytest.approx(X0) and abs(x[-1]) <= 2 * MODEL["delta_m"]
    # Its force is the law's own: Q(z) applied to the x_hat it read.
    law = LtiLaw.from_tf([2100.0, -2000.0], [1.0])
    q = np.array([-law.update(v) for v in x])
    np.testing.assert_allclose(-rec["force_law_N"], q, rtol=0, atol=1e-9)


def test_the_hid_wall_scene_runs_on_the_emulated_rig(rig) -> None:
    """rig/scenes/hid-wall.toml as shipped (a 20 s run of the wall K = 400 N/m on
    hid://1209:4852), the rig's model named for the predictions: it completes
    with every report, the wall pushing the handle out of it."""
    r, model_path = rig
    scene = load_scene(ROOT / "rig" / "scenes" / "hid-wall.toml")
    assert scene.device == "hid://1209:4852" and scene.environment.kind == "wall"

    def lenient(opts: LoopOptions) -> None:
        opts.watchdog_s = 5.0

    logs = model_path.parent / "logs"
    settings = TrialSettings(
        clock="device",
        loop=lenient,
        before_open=r.create,
        after_configure=r.start,
        log_dir=str(logs),
    )
    out = io.StringIO()
    with trial_settings(settings):
        result = run_scene(scene, f"{scene.device}#model={model_path}", stream=out, progress=False)
    (row,) = result.rows
    print("\n" + out.getvalue())
    assert row["experiment"] == "run" and row["reason"] == "completed", row
    (log,) = logs.glob("*.hrlog")
    lf = logfile.load(log)
    assert lf.header["law"]["name"] == "wall" and lf.header["law"]["K_N_per_m"] == K
    assert lf.summary["samples"] + lf.summary["overruns"] >= 20000  # 20 s of reports
    # It pushed the handle out: the spring's K x0 and the damper as the handle left.
    f = lf.records["force_command_N"]
    assert row["peak_force_N"] == pytest.approx(np.abs(f).max(), rel=1e-12)
    assert row["peak_force_N"] > K * X0 and np.all(f <= 0.0)
    assert r.descriptions and all(d["kind"] == "hid" for d in r.descriptions)
    assert "coupled-stability" in result.predictions
