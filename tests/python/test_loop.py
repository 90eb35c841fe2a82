"""hapticrig.loop.run_law on the simulated device: any law, one loop, one log format.

Physics checked: a force pulse of impulse J on a free mass gives it the
velocity J / m; a unilateral wall and an LTI law Q(z) = K both hold a constant
external force at the penetration F / K; an unstable spring is stopped by the
safety monitor. Behaviour checked: the records are the log's, byte for byte; a
simulated device describes itself as a rig (a serial, no model); every refusal
names the value and the fix.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest

import hapticrig
from hapticrig import logfile
from hapticrig.control import ControlLaw, LtiLaw, SpringDamperLaw, VirtualWall
from hapticrig.loop import (
    RECORD_DTYPE,
    ForcePulse,
    InstabilityOptions,
    LoopOptions,
    RealtimeOptions,
    SafetyOptions,
    run_law,
)

# The Phantom without friction, damping or quantization, and no delay: a free mass of 94 g.
FREE = "sim://phantom?b=0&c=0&delta=0&td=0"


def test_records_are_the_log_records_and_the_sim_runs_lockstep(tmp_path: Path) -> None:
    log = tmp_path / "run.hrlog"
    law = SpringDamperLaw(K=300.0, B=0.5, f0=100.0, n=2, T=0.001)
    run = run_law("sim://phantom?x0=0.002", law, LoopOptions(duration_s=0.5), log_path=log)
    s = run.summary
    assert (s.reason, s.usable, s.completed, s.force_zeroed) == ("completed", True, True, True)
    assert s.ticks == s.samples == 500 and s.overruns == 0
    assert run.header["loop"]["clock"] == "lockstep"  # a sim device's natural clock
    assert run.header["law"]["name"] == "spring_damper" and run.header["law"]["K_N_per_m"] == 300
    lf = logfile.load(log)
    assert run.records is not None and run.records.dtype == lf.records.dtype == RECORD_DTYPE
    assert run.records.tobytes() == lf.records.tobytes()
    assert lf.summary["reason"] == "completed"
    assert run.log_path == log and run.log is not None and run.log["records_written"] == 500
    np.testing.assert_array_equal(run.t_s, np.arange(500) * 1e-3)
    # The same run again gives the same records (the law is reset before the first tick).
    again = run_law("sim://phantom?x0=0.002", law, LoopOptions(duration_s=0.5))
    assert again.records is not None
    np.testing.assert_array_equal(again.records["x_hat_m"], run.records["x_hat_m"])


def test_lockstep_virtual_time_changes_only_the_timing_fields(tmp_path: Path) -> None:
    # lockstep_timing=False (an experiment's trial without a log): the same law,
    # safety monitor and forces tick for tick; tick k's host time is the loop start + k T, its
    # compute time 0, and no compute statistics. With a log the host clock is
    # read as always (a log has the host times).
    law = SpringDamperLaw(K=300.0, B=0.5, f0=100.0, n=2, T=0.001)
    timed = run_law("sim://phantom?x0=0.002", law, LoopOptions(duration_s=0.5))
    opts = LoopOptions(duration_s=0.5)
    opts.lockstep_timing = False
    lean = run_law("sim://phantom?x0=0.002", law, opts)
    assert timed.records is not None and lean.records is not None
    same = [n for n in RECORD_DTYPE.names if n not in ("host_time_ns", "compute_ns", "checksum")]
    for name in same:
        np.testing.assert_array_equal(lean.records[name], timed.records[name], err_msg=name)
    host = lean.records["host_time_ns"]  # counted from the header's time origin
    assert host[0] >= 0
    np.testing.assert_array_equal(host - host[0], np.arange(500) * 1_000_000)
    assert not lean.records["compute_ns"].any() and not lean.records["checksum"].any()
    assert timed.records["compute_ns"].any()
    assert lean.summary.statistics["compute"]["count"] == 0
    assert timed.summary.statistics["compute"]["count"] == 500
    assert lean.summary.reason == timed.summary.reason == "completed"
    assert lean.header["loop"]["lockstep_timing"] is False
    assert "lockstep_timing" not in timed.header["loop"]
    logged = run_law("sim://phantom?x0=0.002", law, opts, log_path=tmp_path / "run.hrlog")
    assert logged.records is not None and logged.summary.statistics["compute"]["count"] == 500
    np.testing.assert_array_equal(
        logged.records["force_command_N"], timed.records["force_command_N"]
    )


def test_columns_are_the_records_values_and_the_header_parses_on_demand(tmp_path: Path) -> None:
    # keep_columns: the records' tick, x_hat, force and flags as four arrays, the
    # same values entry for entry (with the records, without them, and in
    # virtual time); the header, kept as JSON text, parses to what the log holds.
    law = SpringDamperLaw(K=300.0, B=0.5, f0=100.0, n=2, T=0.001)
    log = tmp_path / "run.hrlog"
    pulse = ForcePulse.from_impulse(impulse_Ns=1e-3)
    both = run_law(
        "sim://phantom?x0=0.002", law, LoopOptions(duration_s=0.3), excitation=pulse,
        log_path=log, keep_columns=True,
    )  # fmt: skip
    assert both.records is not None and both.columns is not None
    assert set(both.columns) == {"tick", "x_hat_m", "force_command_N", "flags"}
    for name, column in both.columns.items():
        assert column.dtype == RECORD_DTYPE[name] and not column.flags.writeable
        np.testing.assert_array_equal(column, both.records[name], err_msg=name)
    opts = LoopOptions(duration_s=0.3)
    opts.lockstep_timing = False
    lean = run_law(
        "sim://phantom?x0=0.002", law, opts, excitation=pulse, keep_records=False,
        keep_columns=True,
    )  # fmt: skip
    assert lean.records is None and lean.columns is not None
    for name, column in lean.columns.items():
        np.testing.assert_array_equal(column, both.records[name], err_msg=name)
    written = logfile.load(log).header  # the run's header plus the writer's own items
    assert both.header and all(written[k] == v for k, v in both.header.items())
    assert both.excitation == both.header["excitation"] and both.excitation["pulse_ticks"] >= 1
    assert lean.excitation == lean.header["excitation"]
    assert run_law("sim://phantom", law, LoopOptions(duration_s=0.01)).columns is None


def test_a_simulated_device_describes_itself_as_a_rig() -> None:
    law = SpringDamperLaw(K=0.0)
    a = run_law("sim://phantom", law, LoopOptions(duration_s=0.01)).device
    b = run_law("sim://phantom?x0=0.001&m_h=0.1", law, LoopOptions(duration_s=0.01)).device
    c = run_law("sim://phantom?m=0.2", law, LoopOptions(duration_s=0.01)).device
    assert set(a) == {
        "uri", "kind", "name", "serial", "firmware_version", "delta_m", "counts_per_m",
        "max_force_N", "force_resolution_N", "period_s",
    }  # fmt: skip
    assert a["force_resolution_N"] == 0.0  # the force as given, unless a resolution is set
    assert a["kind"] == "sim" and a["serial"].startswith("SIM-") and len(a["serial"]) == 20
    assert a["serial"] == b["serial"]  # who touches it and where it starts: the same device
    assert a["serial"] != c["serial"]  # another plant: another device
    assert a["delta_m"] == 5.25e-5  # exactly the model's Δ, as x̂ = counts Δ uses it
    assert a["counts_per_m"] == pytest.approx(1 / 5.25e-5) and a["period_s"] == 0.001


def test_force_pulse_gives_a_free_mass_the_velocity_of_its_impulse() -> None:
    """J = 10 mN s within 2 N at T = 1 ms: M = 5 samples of 2 N; then v = J / m."""
    opts = LoopOptions(duration_s=0.1)
    opts.safety.max_force_N = 2.0
    opts.safety.velocity_limit_m_s = 0.0
    run = run_law(FREE, SpringDamperLaw(K=0.0), opts, excitation=ForcePulse.from_impulse(0.01))
    exc = run.excitation
    assert (exc["pulse_ticks"], exc["pulse_force_N"]) == (5, pytest.approx(2.0))
    assert exc["impulse_Ns"] == pytest.approx(0.01)
    assert run.records is not None
    f = run.records["force_command_N"]
    np.testing.assert_allclose(f[:5], 2.0)
    assert np.all(f[5:] == 0.0)
    x = run.records["x_hat_m"]
    v = np.diff(x[20:]) / 1e-3
    np.testing.assert_allclose(v, 0.01 / 0.094, rtol=1e-9)


def test_a_stated_pulse_starts_late_and_an_oversized_one_is_refused() -> None:
    opts = LoopOptions(duration_s=0.05)
    opts.safety.max_force_N = 3.0
    pulse = ForcePulse(amplitude_N=1.5, duration_s=0.004, start_s=0.01)
    run = run_law(FREE, SpringDamperLaw(K=0.0), opts, excitation=pulse)
    assert run.records is not None
    f = run.records["force_command_N"]
    assert np.flatnonzero(f).tolist() == [10, 11, 12, 13] and f[10] == 1.5
    with pytest.raises(ValueError, match=r"force pulse amplitude 5 N exceeds the force limit 3 N"):
        run_law(FREE, SpringDamperLaw(K=0.0), opts, excitation=ForcePulse(5.0, 0.002))
    with pytest.raises(ValueError, match="duration_s = 0; give its duration in seconds"):
        ForcePulse(1.0, 0.0)


@pytest.mark.parametrize("kind", ["wall", "lti"])
def test_wall_and_lti_law_hold_a_constant_push_at_f_over_k(kind: str) -> None:
    """0.5 N pushed into K = 500 N/m: at rest at 1 mm (wall: inside it, past x = 0)."""
    K = 500.0
    if kind == "wall":
        law: ControlLaw = VirtualWall(K=K, B=2.0, f0=50.0, n=1, T=0.001, wall_position=0.0)
    else:
        law = LtiLaw.from_tf([K], [1.0])
    # b = 2 Ns/m of plant damping settles the LTI spring (it has no damping of its own).
    run = run_law("sim://phantom?b=2&c=0&delta=0&F_ext=0.5", law, LoopOptions(duration_s=3.0))
    assert run.summary.completed, run.summary.message
    assert run.header["law"]["name"] == kind
    assert run.records is not None
    assert run.records["x_hat_m"][-1] == pytest.approx(0.5 / K, rel=1e-3)
    assert run.records["force_command_N"][-1] == pytest.approx(-0.5, rel=1e-3)


def test_a_wall_never_pulls() -> None:
    """Started outside the wall (x < 0 for a wall at x > 0) and drifting away: zero force."""
    law = VirtualWall(K=500.0, B=1.0, f0=50.0, n=1, T=0.001, wall_position=0.0)
    run = run_law("sim://phantom?x0=-0.002&v0=-0.01", law, LoopOptions(duration_s=0.2))
    assert run.records is not None and np.all(run.records["force_command_N"] == 0.0)


class PythonSpring(ControlLaw):
    """F = -K x_hat, in Python."""

    def __init__(self, K: float, delay_s: float = 0.0) -> None:
        super().__init__()
        self.K = K
        self.delay_s = delay_s
        self.calls = 0

    def update(self, x_hat: float) -> float:
        self.calls += 1
        if self.delay_s:
            time.sleep(self.delay_s)
        return -self.K * x_hat

    def reset(self) -> None:
        self.calls = 0


def test_a_python_law_runs_like_its_cpp_twin_on_lockstep() -> None:
    opts = LoopOptions(duration_s=0.3)
    py = run_law("sim://phantom?x0=0.002", PythonSpring(400.0), opts)
    cpp = run_law("sim://phantom?x0=0.002", SpringDamperLaw(K=400.0), opts)
    assert py.header["law"] == {"name": "python", "class": f"{__name__}.PythonSpring", "T_s": 0.001}
    assert py.records is not None and cpp.records is not None
    np.testing.assert_array_equal(py.records["force_command_N"], cpp.records["force_command_N"])


def test_a_slow_python_law_is_refused_on_a_paced_clock() -> None:
    opts = LoopOptions(duration_s=0.1, clock="host")
    with pytest.raises(ValueError, match=r"the Python law cannot keep time on the host clock"):
        run_law("sim://phantom", PythonSpring(100.0, delay_s=0.0005), opts)
    # A fast one keeps time.
    run = run_law("sim://phantom?x0=0.001", PythonSpring(100.0), opts)
    assert run.summary.completed and run.header["loop"]["clock"] == "host"


def test_a_python_law_that_raises_stops_the_run_naming_the_error() -> None:
    class Broken(ControlLaw):
        def update(self, x_hat: float) -> float:
            raise ZeroDivisionError("no stiffness today")

        def reset(self) -> None:
            pass

    # The safety monitor refuses the non-finite force on the first tick; the run says why.
    run = run_law("sim://phantom", Broken(), LoopOptions(duration_s=0.1))
    s = run.summary
    assert (s.reason, s.ticks, s.force_zeroed) == ("instability", 1, True)
    assert s.message == (
        "instability detector: the control law returned a non-finite force; "
        "the Python law raised: ZeroDivisionError: no stiffness today"
    )


def test_the_safety_monitor_stops_an_unstable_spring() -> None:
    """K = 400 N/m, B = 0, k = 2 samples of delay on the frictionless Phantom: far past the
    boundary (about 2b / (T (1 + 2k)) = 40 N/m), the oscillation grows (x10 in 0.5 s)
    until the instability detector zeroes the force."""
    law = SpringDamperLaw(K=400.0, k=2, T=0.001)
    run = run_law("sim://phantom?c=0&x0=0.001", law, LoopOptions(duration_s=5.0))
    assert run.summary.reason == "instability" and run.summary.force_zeroed
    assert "instability detector" in run.summary.message
    assert run.records is not None and run.records.size < 5000
    assert run.records["force_command_N"][-1] == 0.0


def test_options_are_bound_objects_with_units_in_their_names() -> None:
    opts = LoopOptions(rate_hz=None, duration_s=2.0, clock=None)
    opts.safety.max_force_N = 1.5
    opts.safety.instability.enabled = False
    opts.realtime = RealtimeOptions(fifo_priority=0, cpu=-1)
    d = opts.to_dict()
    assert d["duration_s"] == 2.0 and d["rate_hz"] is None and d["clock"] is None
    assert d["safety"]["max_force_N"] == 1.5 and d["safety"]["instability"]["enabled"] is False
    assert isinstance(opts.safety, SafetyOptions)
    assert isinstance(opts.safety.instability, InstabilityOptions)
    with pytest.raises(
        ValueError, match="clock must be 'host', 'device' or 'lockstep', got 'wall'"
    ):
        LoopOptions(clock="wall")
    with pytest.raises(ValueError, match="duration_s must be positive and finite, got -1 s"):
        LoopOptions(duration_s=-1.0)


def test_refusals_name_the_value_and_the_fix() -> None:
    opts = LoopOptions(duration_s=0.1, rate_hz=2000.0)
    with pytest.raises(
        ValueError,
        match=r"rate 2000 Hz does not match the simulated device's "
        r"period T = 0.001 s .*sim://phantom\?T=0.0005",
    ):
        run_law("sim://phantom", SpringDamperLaw(K=100.0), opts)
    with pytest.raises(
        ValueError,
        match=r"the law's sample period T = 0.002 s does not match "
        r"the loop's 0.001 s \(1000 Hz\); build the law with T=0.001",
    ):
        run_law("sim://phantom", SpringDamperLaw(K=100.0, T=0.002), LoopOptions(duration_s=0.1))
    with pytest.raises(TypeError, match="law must be a hapticrig ControlLaw"):
        run_law("sim://phantom", 42, LoopOptions(duration_s=0.1))  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="device must be a URI string, an object with a 'uri'"):
        run_law(3.0, SpringDamperLaw(K=1.0))


def test_before_run_sees_the_description_and_may_refuse(tmp_path: Path) -> None:
    seen: list[dict] = []

    def refuse(description: dict) -> dict:
        seen.append(description)
        raise RuntimeError("not this device")

    log = tmp_path / "never.hrlog"
    with pytest.raises(RuntimeError, match="not this device"):
        run_law("sim://phantom", SpringDamperLaw(K=1.0), before_run=refuse, log_path=log)
    assert seen[0]["kind"] == "sim" and not log.exists()
    run = run_law(
        "sim://phantom",
        SpringDamperLaw(K=1.0),
        LoopOptions(duration_s=0.01),
        before_run=lambda d: {"checked": d["serial"]},
        log_header={"operator": "test"},
        keep_records=False,
    )
    assert run.header["checked"].startswith("SIM-") and run.header["operator"] == "test"
    assert run.header["hapticrig_version"] == hapticrig.__version__
    assert run.records is None


class Spec:
    """A device spec: anything with a ``uri``; its fragment is the host's note."""

    uri = "sim://phantom?x0=0.001#model=elsewhere.json"


def test_a_device_spec_and_a_law_factory_are_accepted() -> None:
    periods: list[float] = []

    def factory(period_s: float) -> SpringDamperLaw:
        periods.append(period_s)
        return SpringDamperLaw(K=200.0, T=period_s)

    run = run_law(Spec(), factory, LoopOptions(duration_s=0.05))
    assert periods == [0.001] and run.summary.completed
    assert run.device["uri"] == "sim://phantom?x0=0.001"
