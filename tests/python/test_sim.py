"""Simulating scenes from Python (python/hapticrig/sim.py, commands/simulate.py)."""

from __future__ import annotations

import math
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from scipy import linalg

from hapticrig.cli import main
from hapticrig.control import ControlLaw, SpringDamperLaw
from hapticrig.device import open_device
from hapticrig.sim import HumanCoupling, SimulationError, SimulationResult, simulate


def test_result_arrays_and_impulse_is_initial_velocity() -> None:
    r = simulate("sim://phantom?c=0&delta=0", SpringDamperLaw(K=0.0), 0.01, impulse_Ns=0.0094)
    assert isinstance(r, SimulationResult)
    t, x, x_hat, v_hat, F_a, F_h = r
    assert t.shape == x.shape == x_hat.shape == v_hat.shape == F_a.shape == F_h.shape == (11,)
    assert np.allclose(t, np.arange(11) * 1e-3, rtol=0, atol=1e-15)
    # Free mass with damping: x(t) = (v0 m/b)(1 - exp(-b t/m)), v0 = 0.0094 N s / 0.094 kg.
    v0, m, b = 0.1, 0.094, 0.1
    np.testing.assert_allclose(x, v0 * m / b * (1 - np.exp(-b * t / m)), rtol=1e-12, atol=1e-18)
    np.testing.assert_array_equal(x_hat, x)  # delta = 0
    np.testing.assert_array_equal(F_h, 0.0)


def test_linear_scene_equals_the_zoh_discrete_model() -> None:
    # c = 0, delta = 0, td = 5 ms: x matches Eqs. (10)-(12) with G(z) built here.
    m, b, T, k = 0.094, 0.1, 1e-3, 5
    law = SpringDamperLaw(K=150.0, B=0.5, f0=30.0, n=1, k=0, T=T)
    r = simulate("sim://phantom?c=0&delta=0&td=0.005", law, 1.0, impulse_Ns=0.005)
    A = np.array([[0.0, 1.0, 0.0], [0.0, -b / m, 1.0 / m], [0.0, 0.0, 0.0]])
    E = linalg.expm(A * T)
    q = law.impulse_response(r.t.size)
    z = np.array([0.0, 0.005 / m])
    xs = np.empty(r.t.size)
    u = np.zeros(r.t.size)
    for i in range(r.t.size):
        xs[i] = z[0]
        u[i] = -np.dot(q[: i + 1], xs[i::-1])
        f = u[i - k] if i >= k else 0.0
        z = E[:2, :2] @ z + E[:2, 2] * f
    assert np.max(np.abs(r.x - xs)) <= 1e-12 * np.max(np.abs(xs))


def test_friction_holds_the_mass_still() -> None:
    # A press of 0.1 N < c = 0.11 N never moves the Phantom.
    human = HumanCoupling(force=0.1)
    r = simulate("sim://phantom", SpringDamperLaw(K=0.0), 2.0, human=human)
    assert np.all(r.x == 0.0)
    np.testing.assert_array_equal(r.F_h, 0.1)


def test_hand_impedance_and_force_schedule() -> None:
    dev = open_device("sim://phantom?c=0&delta=0")
    human = HumanCoupling(m_h=0.05, b_h=1.0, k_h=100.0, force_schedule=[0.0, 0.5])
    r = simulate(dev, SpringDamperLaw(K=100.0), 3.0, human=human)
    # Static balance of the press 0.5 N against the hand spring and the virtual spring.
    assert r.x[-1] == pytest.approx(0.5 / 200.0, rel=1e-3)
    assert r.F_h[-1] == pytest.approx(0.5 - 100.0 * r.x[-1], rel=1e-3, abs=1e-4)
    assert dev.x0 == 0.0 and dev.v0 == 0.0  # the run does not change the configured state


def test_nan_from_a_python_law_stops_with_a_clear_error() -> None:
    class Broken(ControlLaw):
        def __init__(self) -> None:
            super().__init__()
            self.i = 0

        def update(self, x_hat: float) -> float:
            self.i += 1
            return math.nan if self.i == 4 else -10.0 * x_hat

        def reset(self) -> None:
            self.i = 0

    with pytest.raises(
        SimulationError,
        match=r"tick 3 \(t = 0.003 s\): the control law returned a "
        r"non-finite force \(nan N\)",
    ) as info:
        simulate("sim://phantom", Broken(), 1.0, impulse_Ns=0.001)
    assert info.value.partial.t.size == 4

    class Raises(Broken):
        def update(self, x_hat: float) -> float:
            raise ZeroDivisionError("division by zero")

    with pytest.raises(
        SimulationError, match="the law raised: ZeroDivisionError: division by zero"
    ):
        simulate("sim://phantom", Raises(), 1.0)


def test_bad_arguments_say_what_to_change() -> None:
    with pytest.raises(ValueError, match="duration_s must be positive, got -1.0 s"):
        simulate("sim://phantom", SpringDamperLaw(K=1.0), -1.0)
    with pytest.raises(ValueError, match=r"the law's sample period T = 0.002 s differs"):
        simulate("sim://phantom", SpringDamperLaw(K=1.0, T=0.002), 1.0)


def test_gil_is_released_while_cpp_runs() -> None:
    # While a long C++ run goes on in a worker thread, this thread keeps running
    # Python; were the GIL held, it could not wake until the run had ended.
    law = SpringDamperLaw(K=100.0, B=0.5, f0=30, n=4)
    worker = threading.Thread(
        target=simulate, args=("sim://phantom?td=0.005", law, 2000.0), kwargs={"impulse_Ns": 0.005}
    )
    worker.start()
    wakeups = 0
    while worker.is_alive():
        wakeups += 1
        time.sleep(0.001)
    worker.join()
    assert wakeups >= 10


@pytest.mark.parametrize("suffix", [".npz", ".csv"])
def test_cli_writes_the_columns(
    tmp_path: Path, suffix: str, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / f"run{suffix}"
    rc = main(
        [
            "simulate",
            "--device",
            "sim://phantom?td=0.005",
            "--K",
            "200",
            "--B",
            "0.5",
            "--f0",
            "30",
            "--n",
            "2",
            "--duration",
            "0.5",
            "--impulse",
            "0.005",
            "--out",
            str(out),
        ]
    )
    assert rc == 0
    assert "501 samples" in capsys.readouterr().out
    if suffix == ".npz":
        data = np.load(out)
        cols = {name: data[name] for name in ("t", "x", "x_hat", "v_hat", "F_a", "F_h")}
    else:
        arr = np.genfromtxt(out, delimiter=",", names=True)
        assert arr.dtype.names == ("t", "x", "x_hat", "v_hat", "F_a", "F_h")
        cols = {name: arr[name] for name in arr.dtype.names}
    ref = simulate(
        "sim://phantom?td=0.005", SpringDamperLaw(K=200, B=0.5, f0=30, n=2), 0.5, impulse_Ns=0.005
    )
    for name, col in cols.items():
        np.testing.assert_array_equal(col, getattr(ref, name))


def test_cli_bad_device_is_an_error(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["simulate", "--device", "sim://phantom?foo=1", "--K", "1", "--out", "x.npz"]) == 2
    assert "unknown key 'foo'" in capsys.readouterr().err
