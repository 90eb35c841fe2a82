"""The device model crossing from C++ to Python (python/hapticrig/model.py)."""

from __future__ import annotations

import json
import pickle
from pathlib import Path

import pytest

import hapticrig as hr


def test_shipped_models_are_the_papers_devices() -> None:
    assert {"example", "phantom"} <= set(hr.model_names())
    ex = hr.load_model("example")
    assert (ex.m, ex.b, ex.c, ex.delta, ex.T, ex.td) == (0.25, 0.5, 0.1, 5e-5, 0.001, 0.003)
    assert ex.delay_samples() == 3
    ph = hr.load_model("phantom")
    assert (ph.m, ph.b, ph.c, ph.delta) == (0.094, 0.10, 0.11, 52.5e-6)
    assert (ph.m_std, ph.b_std, ph.c_std) == (0.004, 0.02, 0.04)


def test_named_arguments_and_file_round_trip(tmp_path: Path) -> None:
    d = hr.DeviceModel(
        m=0.1, b=0.2, c=0.05, delta=1e-5, T=1e-4, td=3e-4, name="t", provenance={"by": "test"}
    )
    path = tmp_path / "model.json"
    d.save(str(path))
    e = hr.load_model(path)
    assert e.to_dict() == d.to_dict()
    assert json.loads(path.read_text())["schema"] == "hapticrig.device_model/1"
    assert pickle.loads(pickle.dumps(d)).to_dict() == d.to_dict()


def test_bad_value_error_names_field_value_and_unit() -> None:
    with pytest.raises(ValueError, match=r"mass m must be positive and finite, got -0.2 kg"):
        hr.DeviceModel(m=-0.2, b=0.1, c=0.1, delta=1e-5, T=1e-3)
    with pytest.raises(ValueError, match="sample period T"):
        hr.DeviceModel(m=0.1, b=0.1, c=0.1, delta=1e-5, T=0.0)


def test_unknown_model_lists_shipped_names() -> None:
    with pytest.raises(FileNotFoundError, match="shipped models: .*phantom"):
        hr.load_model("no-such-device")
