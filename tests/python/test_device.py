"""Opening devices by URI and the lifecycle (python/hapticrig/device.py)."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

import hapticrig as hr
from hapticrig.device import IoStatus, LifecycleState, SimDevice, open_device, registered_transports


def test_sim_uris_open_the_shipped_models_with_overrides() -> None:
    dev = open_device("sim://phantom?m=0.12&b=0.2&c=0.05&delta=1.5e-3&td=0.005&kappa=0.25")
    assert isinstance(dev, SimDevice)
    assert (dev.model.m, dev.model.b, dev.model.c, dev.model.delta, dev.model.td) == (
        0.12,
        0.2,
        0.05,
        1.5e-3,
        0.005,
    )
    assert dev.kappa == 0.25
    assert open_device("sim://example").model.m == 0.25
    assert open_device("example").model.m == 0.25  # a bare model name is simulated
    assert "sim" in registered_transports()


def test_model_file_uri(tmp_path: Path) -> None:
    model = hr.DeviceModel(m=0.2, b=0.3, c=0.0, delta=0.0, T=5e-4, name="mine")
    path = tmp_path / "mine.json"
    model.save(str(path))
    dev = open_device(f"sim://{path}?c=0.01")
    assert (dev.model.m, dev.model.T, dev.model.c) == (0.2, 5e-4, 0.01)
    assert dev.info().counts_per_m == 0.0  # unquantized


def test_lifecycle_refuses_force_unless_active() -> None:
    dev = open_device("sim://phantom?v0=0.01")
    assert dev.state == LifecycleState.unconfigured
    assert dev.read()[0] == IoStatus.refused
    dev.configure()
    assert dev.write(1.0) == IoStatus.refused
    status, sample = dev.read()
    assert status == IoStatus.ok and sample.device_time_us == 0
    assert dev.read()[1].device_time_us == 1000  # one period per read after the first
    dev.activate()
    assert dev.write(math.nan) == IoStatus.invalid_command
    assert dev.plant.command == 0.0
    dev.shutdown()
    assert dev.state == LifecycleState.finalized


def test_bad_uris_name_key_value_and_accepted_keys() -> None:
    with pytest.raises(
        ValueError, match=r"unknown key 'mass' \(value '1'\); accepted keys: m, b, c"
    ):
        open_device("sim://phantom?mass=1")
    with pytest.raises(ValueError, match="value 'x' of key 'c' is not a finite number"):
        open_device("sim://phantom?c=x")
    with pytest.raises(ValueError, match=r"kappa must be in \[0, 1\] \(Fig. 3\), got 1.5"):
        open_device("sim://phantom?kappa=1.5")
    with pytest.raises(
        ValueError, match="quantization delta must be non-negative and finite, got -0.001 m"
    ):
        open_device("sim://phantom?delta=-0.001")
    with pytest.raises(ValueError, match="unknown scheme 'foo'; registered transports: "):
        open_device("foo://bar")


def test_device_spec_reads_uris_fragments_and_model_names(tmp_path: Path) -> None:
    from hapticrig.device import DeviceSpec

    spec = DeviceSpec.parse("hid://1209:4852/EMU0001#model=/x/m.json")
    assert (spec.uri, spec.model_ref, spec.scheme, spec.simulated) == (
        "hid://1209:4852/EMU0001",
        "/x/m.json",
        "hid",
        False,
    )
    assert spec.text == "hid://1209:4852/EMU0001#model=/x/m.json" == str(spec)
    assert DeviceSpec.parse("hid://1209:4852", model="phantom").model_ref == "phantom"
    assert DeviceSpec.parse("phantom").uri == "sim://phantom"  # a shipped name is simulated
    path = tmp_path / "m.json"
    hr.DeviceModel(m=0.2, b=0.3, c=0.0, delta=0.0, T=5e-4, name="mine").save(str(path))
    assert DeviceSpec.parse(str(path)).uri == f"sim://{path.resolve()}"
    assert DeviceSpec.parse(spec) is spec
    with pytest.raises(ValueError, match=r"'hid://1209:4852#model=FILE.json'"):
        DeviceSpec.parse("hid://1209:4852#gains=3")
    with pytest.raises(ValueError, match="has no scheme"):
        DeviceSpec("phantom")


def test_device_spec_resolves_the_model_and_refuses_simulator_keys_on_a_rig(
    tmp_path: Path,
) -> None:
    from hapticrig.device import DeviceSpec, SimulatorOnly

    sim = DeviceSpec.parse("sim://phantom").with_keys({"td": 0.005, "kappa": 0.25})
    assert sim.uri == "sim://phantom?td=0.005&kappa=0.25"
    assert sim.model().td == 0.005 and sim.kappa() == 0.25
    path = tmp_path / "m.json"
    hr.DeviceModel(m=0.123, b=0.3, c=0.0, delta=0.0, T=1e-3, name="rig").save(str(path))
    rig = DeviceSpec.parse(f"hid://1209:4852/EMU0001#model={path}")
    assert rig.model().m == 0.123  # the fragment's model, never the device's
    with pytest.raises(ValueError, match=r"reports no model.*'usb://1209:4852#model=FILE.json'"):
        DeviceSpec.parse("usb://1209:4852").model()
    with pytest.raises(SimulatorOnly, match=r"scene keys \(m_h\) set elements of the simulated"):
        rig.with_keys({"m_h": 0.1}, what="scene keys")
    with pytest.raises(SimulatorOnly, match="kappa is known only for a simulated device"):
        rig.kappa()
    assert rig.with_keys({}) is rig
