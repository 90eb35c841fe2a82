"""Property-based tests (hypothesis) of the four readers of outside files: the device
model (``model.json``, read by C++ ``DeviceModel::Load``), the scene (TOML), the
safe-gains envelope (``gains.json``) and the loop log (``.hrlog``).

The property: a malformed file is rejected with a ``ValueError`` subclass whose
message names the file, the field and the problem; never another exception type,
never a silent acceptance of a value outside the field's physical range (a mass
must be positive, a period positive, a damping non-negative). Valid files are built
from the shipped ones and then broken one field at a time, so every rejection is
attributable to exactly one field. Arbitrary bytes are also fed to each reader.
"""

from __future__ import annotations

import json
import string
import tempfile
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from hapticrig.envelope import EnvelopeError, load_envelope
from hapticrig.logfile import LogFormatError, read_header
from hapticrig.model import load_model
from hapticrig.scene import SceneError, load_scene

ROOT = Path(__file__).resolve().parents[3]
PHANTOM = json.loads((ROOT / "calibration/phantom/model.json").read_text())
SCENE = (ROOT / "calibration/phantom/fig20.toml").read_text()
FAST = settings(
    max_examples=30, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)

# What the C++ validator calls each physical field, and its admissible range.
MODEL_FIELDS = {
    "m_kg": ("mass m", "positive"),
    "b_Ns_per_m": ("viscous damping b", "non-negative"),
    "c_N": ("Coulomb friction c", "non-negative"),
    "delta_m": ("quantization delta", "non-negative"),
    "T_s": ("sample period T", "positive"),
    "td_s": ("delay td", "non-negative"),
}

not_a_number = st.one_of(
    st.text(max_size=8),
    st.booleans(),
    st.lists(st.integers(), max_size=3),
    st.dictionaries(st.text(max_size=3), st.integers(), max_size=2),
)


def _write(data: bytes | str, suffix: str) -> Path:
    with tempfile.NamedTemporaryFile(suffix=suffix, delete=False) as f:
        f.write(data.encode() if isinstance(data, str) else data)
    return Path(f.name)


def _accepts_or_names_the_file(reader: Any, path: Path, error: type[Exception]) -> None:
    """Run ``reader(path)``: it may accept the file, or refuse it with ``error`` naming
    the file; any other exception fails the test."""
    try:
        reader(path)
    except error as exc:
        assert str(path) in str(exc), f"message does not name the file: {exc}"
    finally:
        path.unlink(missing_ok=True)


def _rejects(reader: Any, path: Path, error: type[Exception], *parts: str) -> str:
    """Run ``reader(path)``; it must raise ``error`` naming the file and every part."""
    try:
        with pytest.raises(error) as info:
            reader(path)
    finally:
        path.unlink()
    text = str(info.value)
    assert str(path) in text, f"message does not name the file: {text}"
    for p in parts:
        assert p in text, f"message does not name {p!r}: {text}"
    return text


# --- device model ----------------------------------------------------------------


@FAST
@given(field=st.sampled_from(sorted(MODEL_FIELDS)), value=not_a_number)
def test_model_field_of_the_wrong_type_is_named(field: str, value: Any) -> None:
    path = _write(json.dumps({**PHANTOM, field: value}), ".json")
    _rejects(load_model, path, ValueError, f"field '{field}' must be a number")


@FAST
@given(field=st.sampled_from(sorted(MODEL_FIELDS)))
def test_model_missing_field_is_named(field: str) -> None:
    model = {k: v for k, v in PHANTOM.items() if k != field}
    _rejects(load_model, _write(json.dumps(model), ".json"), ValueError, f"missing field '{field}'")


@FAST
@given(
    field=st.sampled_from(sorted(MODEL_FIELDS)),
    value=st.floats(max_value=0.0, allow_nan=False, allow_infinity=False),
)
def test_model_value_outside_its_physical_range_is_named(field: str, value: float) -> None:
    """m and T must be > 0, the rest >= 0: a value at or below the bound is refused."""
    name, rule = MODEL_FIELDS[field]
    if rule == "non-negative" and value == 0.0:
        value = -1e-3
    path = _write(json.dumps({**PHANTOM, field: value}), ".json")
    text = _rejects(load_model, path, ValueError, name)
    assert "must be" in text


@FAST
@given(field=st.sampled_from(sorted(MODEL_FIELDS)), exponent=st.integers(309, 100000))
def test_model_number_beyond_double_range_is_named(field: str, exponent: int) -> None:
    """1e309 overflows a double: the reader must say so, not crash (found by the
    device_model fuzzer, tests/fuzz/device_model/regressions/)."""
    text = json.dumps({**PHANTOM, field: 1.5}).replace(
        f'"{field}": 1.5', f'"{field}": 1e{exponent}'
    )
    _rejects(load_model, _write(text, ".json"), ValueError, "not valid JSON", "number overflow")


@FAST
@given(data=st.binary(max_size=300))
def test_model_arbitrary_bytes_load_or_raise_value_error_naming_the_file(data: bytes) -> None:
    path = _write(data, ".json")
    _accepts_or_names_the_file(load_model, path, ValueError)


# --- scene -----------------------------------------------------------------------


@FAST
@given(
    key=st.sampled_from(["K", "B", "f0"]),
    value=st.one_of(
        st.text(alphabet=string.ascii_letters + string.digits + " ", max_size=5).map(
            lambda t: f'"{t}"'
        ),
        st.just("[1, 2]"),
        st.just("true"),
    ),
)
def test_scene_environment_number_of_the_wrong_type_is_named(key: str, value: str) -> None:
    text = SCENE.replace(f"\n{key} = ", f"\n{key} = {value}\n#", 1)
    _rejects(load_scene, _write(text, ".toml"), SceneError, f"[environment].{key}")


@FAST
@given(n=st.integers(-(2**63), -1) | st.integers(17, 2**63 - 1))
def test_scene_filter_order_outside_the_loops_range_is_named(n: int) -> None:
    """n counts first-order low-pass stages: 0..16 (the loop's VelocityFilter)."""
    text = SCENE.replace("\nn = 1\n", f"\nn = {n}\n", 1)
    _rejects(load_scene, _write(text, ".toml"), SceneError, "[environment].n", ">= 0", "16")


@FAST
@given(
    key=st.sampled_from(["uri", "name"]),
    text=st.text(alphabet=string.ascii_letters + "/:.", max_size=6),
)
def test_scene_string_with_a_nul_character_is_named(key: str, text: str) -> None:
    """A NUL in a name or path is refused (found by fuzzing: a model path with a NUL
    made pathlib raise a bare ValueError)."""
    table = "device" if key == "uri" else "scene"
    old = 'uri = "sim://phantom?td=0.005"' if key == "uri" else 'name = "phantom-fig20"'
    doc = SCENE.replace(old, f'{key} = "{text}\\u0000x.json"', 1)
    _rejects(load_scene, _write(doc, ".toml"), SceneError, f"[{table}].{key}", "NUL")


@FAST
@given(data=st.binary(max_size=300))
def test_scene_arbitrary_bytes_raise_scene_error_naming_the_file(data: bytes) -> None:
    path = _write(data, ".toml")
    _accepts_or_names_the_file(load_scene, path, SceneError)


# --- gains envelope --------------------------------------------------------------


@pytest.fixture(scope="module")
def envelope_json() -> dict[str, Any]:
    from hapticrig.envelope import model_hash

    return {
        "schema": "hapticrig.gains_envelope/1",
        "device_model": PHANTOM,
        "model_hash": model_hash(PHANTOM),
        "criterion": "uncoupled stability (Eq. 22)",
        "margin": 0.8,
        "regions": [
            {
                "name": "n1",
                "n": 1,
                "f0_Hz": [20.0, 100.0],
                "B_Ns_per_m": [0.0, 1.0],
                "K_N_per_m": [0.0, 300.0],
                "margin": 0.8,
            }
        ],
    }


@FAST
@given(
    key=st.sampled_from(["f0_Hz", "B_Ns_per_m", "K_N_per_m"]),
    value=st.one_of(
        not_a_number.filter(lambda v: not (isinstance(v, list) and len(v) == 2)),
        st.tuples(st.floats(1, 2), st.floats(-2, 0.5)).map(list),
    ),
)
def test_envelope_bad_interval_is_named(
    envelope_json: dict[str, Any], key: str, value: Any
) -> None:
    region = {**envelope_json["regions"][0], key: value}
    path = _write(json.dumps({**envelope_json, "regions": [region]}), ".json")
    _rejects(load_envelope, path, EnvelopeError, f"regions[0]: '{key}' must be [low, high]")


@FAST
@given(field=st.sampled_from(sorted(MODEL_FIELDS)), value=st.floats(0.001, 10.0))
def test_envelope_edited_model_breaks_the_hash(
    envelope_json: dict[str, Any], field: str, value: float
) -> None:
    """Editing the device model inside the file without re-hashing is detected."""
    if value == PHANTOM[field]:
        value *= 2
    model = {**PHANTOM, field: value}
    path = _write(json.dumps({**envelope_json, "device_model": model}), ".json")
    _rejects(load_envelope, path, EnvelopeError, "model_hash", "does not match")


@FAST
@given(
    key=st.sampled_from(["f0_Hz", "B_Ns_per_m", "K_N_per_m"]),
    end=st.sampled_from([0, 1]),
    value=st.sampled_from([float("inf"), float("-inf"), float("nan")]),
)
def test_envelope_non_finite_interval_end_is_named(
    envelope_json: dict[str, Any], key: str, end: int, value: float
) -> None:
    """An envelope bounds every gain: [0, Infinity] (which Python's JSON reads) would
    let any stiffness through, so non-finite ends are refused (found by the envelope
    fuzzer's invariants, tests/fuzz/envelope)."""
    region = dict(envelope_json["regions"][0])
    interval = list(region[key])
    interval[end] = value
    region[key] = interval
    path = _write(json.dumps({**envelope_json, "regions": [region]}), ".json")
    _rejects(load_envelope, path, EnvelopeError, f"'{key}'", "finite numbers")


@FAST
@given(
    key=st.sampled_from(["f0_Hz", "B_Ns_per_m", "K_N_per_m"]),
    low=st.floats(-1e6, 0.0, allow_nan=False),
)
def test_envelope_interval_below_its_physical_floor_is_named(
    envelope_json: dict[str, Any], key: str, low: float
) -> None:
    """Cut-offs are > 0 Hz, damping and stiffness >= 0."""
    if key != "f0_Hz" and low == 0.0:
        low = -1e-3
    region = {**envelope_json["regions"][0], key: [low, 10.0]}
    path = _write(json.dumps({**envelope_json, "regions": [region]}), ".json")
    _rejects(load_envelope, path, EnvelopeError, f"'{key}' low end must be")


@FAST
@given(key=st.sampled_from(["n", "margin"]), value=st.booleans())
def test_envelope_boolean_for_a_number_is_named(
    envelope_json: dict[str, Any], key: str, value: bool
) -> None:
    """JSON true is not a filter order or a margin (Python would read it as 1)."""
    region = {**envelope_json["regions"][0], key: value}
    path = _write(json.dumps({**envelope_json, "regions": [region]}), ".json")
    _rejects(load_envelope, path, EnvelopeError, f"'{key}' must be")


@FAST
@given(excess=st.floats(1.0001, 100.0))
def test_envelope_stiffness_above_its_own_stability_limit_is_named(
    envelope_json: dict[str, Any], excess: float
) -> None:
    """A hand-edited K limit above the region's predicted stability limit is refused."""
    region = {**envelope_json["regions"][0], "stability_limit_N_per_m": 300.0}
    region["K_N_per_m"] = [0.0, 300.0 * excess]
    path = _write(json.dumps({**envelope_json, "regions": [region]}), ".json")
    _rejects(load_envelope, path, EnvelopeError, "stability limit 300 N/m")


@FAST
@given(field=st.sampled_from(sorted(MODEL_FIELDS)))
def test_envelope_for_an_invalid_device_model_is_named(
    envelope_json: dict[str, Any], field: str
) -> None:
    """A consistent hash does not make a model valid: the model validator still runs
    (found by the envelope fuzzer: an unknown model schema was accepted)."""
    from hapticrig.envelope import model_hash

    model = {**PHANTOM, field: -1.0}
    doc = {**envelope_json, "device_model": model, "model_hash": model_hash(model)}
    name, _ = MODEL_FIELDS[field]
    _rejects(load_envelope, _write(json.dumps(doc), ".json"), EnvelopeError, "device model", name)


@FAST
@given(
    doc=st.recursive(
        st.none() | st.booleans() | st.integers() | st.text(max_size=4),
        lambda c: st.lists(c, max_size=3) | st.dictionaries(st.text(max_size=6), c, max_size=3),
        max_leaves=8,
    )
)
def test_envelope_arbitrary_json_raises_envelope_error_naming_the_file(doc: Any) -> None:
    _rejects(load_envelope, _write(json.dumps(doc), ".json"), EnvelopeError)


@FAST
@given(data=st.binary(max_size=200))
def test_envelope_arbitrary_bytes_raise_envelope_error_naming_the_file(data: bytes) -> None:
    _rejects(load_envelope, _write(data, ".json"), EnvelopeError)


# --- log file --------------------------------------------------------------------


def _log(header: Any, header_bytes: int = 512, first: str | None = None) -> bytes:
    line = (first or f"HAPTICRIG-LOG 1 header_bytes={header_bytes} record_bytes=96") + "\n"
    body = json.dumps(header).encode()
    return line.encode() + body + b" " * max(header_bytes - len(line) - len(body), 0)


@FAST
@given(size=st.integers(min_value=-(10**6), max_value=10**12))
def test_log_header_size_that_does_not_fit_the_file_is_named(size: int) -> None:
    data = _log(
        {"schema": "hapticrig.log/1"}, 512, f"HAPTICRIG-LOG 1 header_bytes={size} record_bytes=96"
    )
    path = _write(data, ".hrlog")
    if 60 < size <= len(data):  # fits: a JSON body with trailing bytes or a valid header
        _accepts_or_names_the_file(read_header, path, LogFormatError)
        return
    _rejects(read_header, path, LogFormatError, "header")


@FAST
@given(item=st.text(alphabet="abc=_0123456789 -", max_size=12))
def test_log_malformed_first_line_is_named(item: str) -> None:
    data = _log({}, 256, f"HAPTICRIG-LOG 1 {item}")
    path = _write(data, ".hrlog")
    _accepts_or_names_the_file(read_header, path, LogFormatError)


@FAST
@given(
    header=st.one_of(
        st.lists(st.integers(), max_size=3),
        st.integers(),
        st.just({"record_bytes": "x"}),
        st.just({"record_bytes": [96]}),
        st.just({"record_bytes": 64}),
    )
)
def test_log_header_that_is_not_a_log_header_is_named(header: Any) -> None:
    _rejects(read_header, _write(_log(header), ".hrlog"), LogFormatError, "header")


@FAST
@given(data=st.binary(max_size=400))
def test_log_arbitrary_bytes_raise_log_format_error_naming_the_file(data: bytes) -> None:
    path = _write(b"HAPTICRIG-LOG 1 " + data, ".hrlog")
    _accepts_or_names_the_file(read_header, path, LogFormatError)


@FAST
@given(
    fields=st.one_of(
        st.none(),
        st.integers(),
        st.just([{"name": "tick"}]),
        st.just([{"name": "tick", "type": "<u8", "offset": "x"}]),
        st.just([{"name": "tick", "type": "no-such-type", "offset": 0}]),
    )
)
def test_log_load_with_bad_record_fields_is_named(fields: Any) -> None:
    """The header's 'fields' describe the 96-byte records; without them no record can be
    decoded, so ``load`` refuses the file instead of guessing a layout."""
    from hapticrig.logfile import load

    header = {"schema": "hapticrig.log/1", "record_bytes": 96}
    if fields is not None:
        header["fields"] = fields
    path = _write(_log(header) + bytes(96), ".hrlog")
    _rejects(load, path, LogFormatError, "'fields'")


@FAST
@given(record_bytes=st.integers(0, 4096).filter(lambda b: b != 96))
def test_log_record_size_other_than_the_schema_is_named(record_bytes: int) -> None:
    """hapticrig.log/1 records are 96 bytes: another size is another format."""
    from hapticrig.logfile import load

    header = {"schema": "hapticrig.log/1", "record_bytes": record_bytes}
    first = f"HAPTICRIG-LOG 1 header_bytes=512 record_bytes={record_bytes}"
    _rejects(load, _write(_log(header, 512, first), ".hrlog"), LogFormatError, "96 bytes")


@FAST
@given(
    field=st.sampled_from(["host_time_ns", "tick", "flags"]),
    change=st.sampled_from(
        [("type", "O"), ("type", "<f16"), ("offset", 96), ("offset", -8), ("offset", True)]
    ),
)
def test_log_record_field_that_does_not_fit_the_record_is_named(
    field: str, change: tuple[str, Any]
) -> None:
    """Object dtypes, unknown types and fields outside the 96 bytes are refused."""
    from hapticrig.logfile import load

    good = read_header(ROOT / "tests/fuzz/log_file/corpus/run-lockstep-clean.hrlog")
    fields = [
        dict(f, **({change[0]: change[1]} if f["name"] == field else {})) for f in good["fields"]
    ]
    header = {**good, "fields": fields}
    path = _write(_log(header, 16384) + bytes(96), ".hrlog")
    _rejects(load, path, LogFormatError, f"('{field}')")
