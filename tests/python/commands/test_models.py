"""``hapticrig models``: the shipped device models, one shown in SI units or as JSON."""

from __future__ import annotations

import json

from hapticrig.cli import main


def test_lists_the_shipped_models_and_shows_one_as_standard_json(capsys) -> None:
    assert main(["models", "--json"]) == 0
    listed = json.loads(capsys.readouterr().out)
    assert {"example", "phantom"} <= set(listed["models"])
    assert main(["models", "phantom", "--json"]) == 0
    text = capsys.readouterr().out
    model = json.loads(text)  # standard JSON: no NaN/Infinity tokens
    assert "NaN" not in text and "Infinity" not in text
    # Table IV l2 fit of the Phantom: 94 g, 0.10 Ns/m, 0.11 N, 52.5 um, T = 1 ms
    assert (model["m_kg"], model["b_Ns_per_m"], model["c_N"]) == (0.094, 0.1, 0.11)
    assert model["delta_m"] == 5.25e-05 and model["T_s"] == 0.001
    assert main(["models", "example"]) == 0
    assert "m = 0.25 kg, b = 0.5 Ns/m, c = 0.1 N" in capsys.readouterr().out


def test_an_unknown_model_names_the_shipped_ones(capsys) -> None:
    assert main(["models", "nosuch"]) == 2
    err = capsys.readouterr().err
    assert "device model 'nosuch' is neither a file nor a shipped model" in err
    assert "example" in err and "phantom" in err
