"""Shared ``--device`` and model-override flags (python/hapticrig/commands/_device_args.py):
the device layer reads ``--device``, so every way of naming a model works."""

from __future__ import annotations

import argparse
import json

import pytest

from hapticrig.commands._device_args import add_model_arguments, model_from_args


def _args(*argv: str) -> argparse.Namespace:
    p = argparse.ArgumentParser()
    add_model_arguments(p)
    return p.parse_args(list(argv))


def test_device_names_a_model_by_name_uri_or_rig_fragment(tmp_path) -> None:
    assert model_from_args(_args()).name == "phantom"  # the default shipped model
    assert model_from_args(_args("--device", "sim://phantom?td=0.005")).td == 0.005
    path = tmp_path / "rig.json"
    data = {
        "schema": "hapticrig.device_model/1",
        "name": "rig",
        "m_kg": 0.123,
        "b_Ns_per_m": 0.1,
        "c_N": 0.0,
        "delta_m": 2.5e-5,
        "T_s": 0.001,
        "td_s": 0.0,
        "max_force_N": 8.0,
    }
    path.write_text(json.dumps(data))
    assert model_from_args(_args("--device", f"hid://1209:4852/SN1#model={path}")).m == 0.123
    # a flag overrides the named model's field
    assert model_from_args(_args("--device", str(path), "--m", "0.2")).m == 0.2


def test_a_rig_without_a_model_is_refused_with_the_fix() -> None:
    with pytest.raises(ValueError, match=r"'hid://1209:4852#model=FILE.json'"):
        model_from_args(_args("--device", "hid://1209:4852"))
