"""The two gains-envelope readers agree: the C++ one the loop enforces
(``hapticrig.loop.read_gains_envelope`` / ``check_gains_envelope``, safety/gains_envelope.h)
and the Python one (``hapticrig.envelope``), which stays for friendlier messages.

On every file of the envelope fuzz corpus and its regressions both accept or both
refuse (naming the file); on every accepted file they read the same regions and
answer the same gains with the same sentences; and the model hash is the same
bytes on the shipped model files and on random parameter values (canonical JSON
with Python's float repr, SHA-256).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from hapticrig._core import gains_model_hash

from hapticrig import DeviceModel
from hapticrig.envelope import EnvelopeError, check_gains, load_envelope, model_hash
from hapticrig.loop import GainsEnvelopeError, check_gains_envelope, read_gains_envelope

ROOT = Path(__file__).resolve().parents[2]
FUZZ = ROOT / "tests" / "fuzz" / "envelope"
FILES = sorted(p for sub in ("corpus", "regressions") for p in (FUZZ / sub).iterdir())


def _python(path: Path) -> dict | str:
    try:
        return load_envelope(path)
    except EnvelopeError as exc:
        return str(exc)


def _cpp(path: Path) -> dict | str:
    try:
        return read_gains_envelope(path)
    except GainsEnvelopeError as exc:
        return str(exc)


def test_corpus_has_accepted_and_refused_files_of_both_schemas() -> None:
    """The agreement below is tested on both outcomes and both schema versions."""
    outcomes = {p.name: isinstance(_python(p), dict) for p in FILES}
    assert sum(outcomes.values()) >= 5 and sum(not v for v in outcomes.values()) >= 20
    assert outcomes["v2-margin-gains.json"] and outcomes["v2-confidence-gains.json"]


@pytest.mark.parametrize("path", FILES, ids=lambda p: f"{p.parent.name}/{p.name}")
def test_both_readers_accept_or_refuse_the_same_file(path: Path) -> None:
    py, cpp = _python(path), _cpp(path)
    assert isinstance(py, dict) == isinstance(cpp, dict), f"python: {py!s:.300}\nc++: {cpp!s:.300}"
    if isinstance(py, str):
        assert str(path) in py and str(path) in cpp  # both name the file
        return
    assert isinstance(cpp, dict)
    assert cpp["model_hash"] == py["model_hash"]
    assert cpp["schema"] == py["schema"]
    assert cpp["device_serial"] == py.get("device_serial")
    assert len(cpp["regions"]) == len(py["regions"])
    for c, p in zip(cpp["regions"], py["regions"], strict=True):
        assert c["n"] == p["n"] and c["name"] == p.get("name", "")
        for key in ("f0_Hz", "B_Ns_per_m", "K_N_per_m"):
            assert c[key] == [float(x) for x in p[key]]


def _probe_gains(envelope: dict) -> list[tuple[float, float, float, int]]:
    """Gains at, inside and just outside every edge of every region."""
    out = []
    for r in envelope["regions"]:
        f_lo, f_hi = r["f0_Hz"]
        b_lo, b_hi = r["B_Ns_per_m"]
        k_lo, k_hi = r["K_N_per_m"]
        f, b = 0.5 * (f_lo + f_hi), 0.5 * (b_lo + b_hi)
        n = r["n"]
        for K in (k_lo, 0.5 * (k_lo + k_hi), k_hi, math.nextafter(k_hi, math.inf), 2 * k_hi + 1):
            out.append((K, b, f, n))
        out += [(k_hi, b_hi * 1.01 + 0.01, f, n), (k_hi, b, f_hi * 1.01, n), (k_hi, b, f, n + 1)]
    return out


@pytest.mark.parametrize(
    "path", [p for p in FILES if isinstance(_python(p), dict)], ids=lambda p: p.name
)
def test_both_checks_give_the_same_verdict_and_sentences(path: Path) -> None:
    """Inside or not, the same region, the same limit and word for word the same
    violations (the message names the limit that was exceeded)."""
    envelope = load_envelope(path)
    serial = envelope.get("device_serial") or ""
    for K, B, f0, n in _probe_gains(envelope):
        py = check_gains(envelope, K, B, f0, n, device_serial=serial or None)
        cpp = check_gains_envelope(path, K, B, f0, n, serial=serial)
        assert cpp["inside"] == py.inside, (K, B, f0, n)
        assert cpp["violations"] == py.violations
        assert cpp["region"] == py.region and cpp["limit_K_N_per_m"] == py.limit_K_N_per_m
    if serial:  # another device: both name the serial
        cpp = check_gains_envelope(path, 0.0, 0.0, 1.0, 0, uri="sim://x", serial="SIM-other")
        assert f"the envelope is for the device with serial '{serial}'" in cpp["violations"][0]


def test_model_hash_is_the_same_bytes_in_cpp_and_python() -> None:
    """On the shipped model files (as written and as loaded) and on 2000 random
    parameter sets spanning 1e-300..1e300 (every branch of Python's float repr)."""
    for path in sorted((ROOT / "calibration").glob("*/model.json")):
        d = json.loads(path.read_text())
        assert gains_model_hash(d) == model_hash(d), path
        m = DeviceModel.load(str(path))
        assert gains_model_hash(m) == model_hash(m), path
    rng = np.random.default_rng(13)
    keys = ("m_kg", "b_Ns_per_m", "c_N", "delta_m", "T_s", "td_s", "max_force_N")
    for _ in range(2000):
        mantissa = rng.uniform(-10, 10, size=7)
        exponent = rng.integers(-300, 300, size=7)
        d = {k: float(a * 10.0**e) for k, a, e in zip(keys, mantissa, exponent, strict=True)}
        d["td_s"] = float(rng.integers(0, 5))  # an int-valued float ("3.0")
        if rng.random() < 0.2:
            del d["max_force_N"]  # absent: 0.0 on both sides
        assert gains_model_hash(d) == model_hash(d), d
