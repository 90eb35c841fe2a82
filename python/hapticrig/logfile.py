"""Reading hapticrig loop logs (schema ``hapticrig.log/1``) into numpy.

A log file is an ASCII first line ``HAPTICRIG-LOG 1 header_bytes=H record_bytes=96``,
a JSON header padded with spaces to ``H`` bytes (record schema with units, device
description, control-law gains, loop settings, time origin, and, when the run ended
cleanly, a ``summary`` with the loop statistics), then one fixed-size little-endian
record per loop tick (see ``cpp/include/hapticrig/logging/log_record.h``).

The records load in one call::

    records = hapticrig.logfile.load("run.hrlog").records   # numpy structured array
    # or, by hand:  np.fromfile(path, dtype=record_dtype(h), offset=h["header_bytes"])

A run killed mid-write leaves a torn last record (the file length is not ``H + 96 k``);
:func:`load` ignores it and reports its size. Each record carries a checksum
(``(0x9E3779B9 + sum_i (2i+1) w_i) mod 2^32`` over its first 23 uint32 words ``w``),
verified vectorised on load.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "LogFile",
    "LogFormatError",
    "LogInfo",
    "RECORD_BYTES",
    "export_csv",
    "export_mcap",
    "info",
    "load",
    "read_header",
    "record_dtype",
    "verify_checksums",
]

MAGIC = b"HAPTICRIG-LOG 1"


class LogFormatError(ValueError):
    """The file is not a readable hapticrig log."""


def read_header(path: str | os.PathLike[str]) -> dict[str, Any]:
    """The JSON header of the log at ``path`` (with ``header_bytes`` filled in).

    Raises
    ------
    LogFormatError
        If the file does not start with the ``HAPTICRIG-LOG 1`` line or its header is
        not JSON.
    """
    path = Path(path)
    with path.open("rb") as f:
        first = f.readline(256)
        if not first.startswith(MAGIC):
            raise LogFormatError(f"{path} is not a hapticrig log (no 'HAPTICRIG-LOG 1' line)")
        try:
            fields = dict(item.split("=", 1) for item in first.decode().split()[2:])
            header_bytes = int(fields["header_bytes"])
            record_bytes = int(fields["record_bytes"])
        except (KeyError, ValueError) as exc:
            raise LogFormatError(f"{path}: malformed first line {first!r}") from exc
        if not len(first) < header_bytes <= os.fstat(f.fileno()).st_size:
            raise LogFormatError(
                f"{path}: header_bytes={header_bytes} does not fit the file "
                f"({os.fstat(f.fileno()).st_size} bytes); the header is cut short or corrupt"
            )
        body = f.read(header_bytes - len(first))
    if len(body) != header_bytes - len(first):
        raise LogFormatError(
            f"{path}: header cut short ({len(body) + len(first)} of {header_bytes} bytes)"
        )
    try:
        header = json.loads(body.decode().strip())
    except ValueError as exc:
        raise LogFormatError(f"{path}: header is not valid JSON: {exc}") from exc
    if not isinstance(header, dict):
        raise LogFormatError(f"{path}: header must be a JSON object, got {type(header).__name__}")
    header["header_bytes"] = header_bytes
    header.setdefault("record_bytes", record_bytes)
    if header["record_bytes"] != record_bytes:
        raise LogFormatError(f"{path}: record_bytes disagree between line 1 and header")
    return header


RECORD_BYTES = 96
# Field types a record may hold (little-endian scalars), and the fields the readers use.
_FIELD_TYPES = frozenset(
    ["<i8", "<u8", "<f8", "<i4", "<u4", "<f4", "<i2", "<u2", "|i1", "|u1", "i1", "u1"]
)
_REQUIRED_FIELDS = ("host_time_ns", "tick", "flags")


def record_dtype(header: dict[str, Any]) -> np.dtype:
    """The numpy structured dtype of one record, from the header's ``fields``."""
    fields = header["fields"]
    dt = np.dtype(
        {
            "names": [f["name"] for f in fields],
            "formats": [f["type"] for f in fields],
            "offsets": [int(f["offset"]) for f in fields],
            "itemsize": int(header["record_bytes"]),
        }
    )
    return dt


def _check_layout(header: dict[str, Any], path: Path) -> None:
    """Refuse a header whose record layout this reader cannot read (names the field)."""
    record_bytes = header.get("record_bytes")
    if record_bytes != RECORD_BYTES:
        raise LogFormatError(
            f"{path}: record_bytes = {record_bytes!r}, but hapticrig.log/1 records are "
            f"{RECORD_BYTES} bytes; the file is corrupt or from another format version"
        )
    fields = header.get("fields")
    if not isinstance(fields, list) or not fields:
        raise LogFormatError(
            f"{path}: header 'fields' must be a non-empty list of the record fields "
            "(name, type, offset)"
        )
    for i, f in enumerate(fields):
        where = f"{path}: header 'fields'[{i}]"
        if not isinstance(f, dict):
            raise LogFormatError(f"{where} must be an object with name, type, offset")
        name, kind, offset = f.get("name"), f.get("type"), f.get("offset")
        if not isinstance(name, str) or not name:
            raise LogFormatError(f"{where}: 'name' must be a non-empty string, got {name!r}")
        if kind not in _FIELD_TYPES:
            raise LogFormatError(
                f"{where} ('{name}'): type {kind!r} is not one of {', '.join(sorted(_FIELD_TYPES))}"
            )
        size = np.dtype(kind).itemsize
        if (
            not isinstance(offset, int)
            or isinstance(offset, bool)
            or not 0 <= offset <= RECORD_BYTES - size
        ):
            raise LogFormatError(
                f"{where} ('{name}'): offset {offset!r} does not fit a {size}-byte field in a "
                f"{RECORD_BYTES}-byte record"
            )
    names = [f["name"] for f in fields]
    missing = [n for n in _REQUIRED_FIELDS if n not in names]
    if missing:
        raise LogFormatError(f"{path}: header 'fields' lacks {', '.join(missing)}")
    if len(set(names)) != len(names):
        raise LogFormatError(f"{path}: header 'fields' names a field twice")
    flags = header.get("flags", {})
    if not isinstance(flags, dict) or not all(
        isinstance(v, int) and not isinstance(v, bool) and 0 <= v < 2**32 for v in flags.values()
    ):
        raise LogFormatError(
            f"{path}: header 'flags' must map flag names to 32-bit bit masks, got {flags!r}"
        )
    for key in ("loop", "summary"):
        if header.get(key) is not None and not isinstance(header[key], dict):
            raise LogFormatError(f"{path}: header '{key}' must be an object")
    summary = header.get("summary") or {}
    for key in ("overruns", "dropped"):
        value = summary.get(key, 0)
        if not isinstance(value, int) or isinstance(value, bool) or value < 0:
            raise LogFormatError(f"{path}: summary '{key}' must be a count >= 0, got {value!r}")


def verify_checksums(records: np.ndarray) -> np.ndarray:
    """Boolean array: True where a record's checksum matches its contents."""
    if records.size == 0:
        return np.zeros(0, dtype=bool)
    words = np.ascontiguousarray(records).view(np.dtype("<u4")).reshape(records.size, -1)
    weights = 2 * np.arange(23, dtype=np.uint64) + 1
    total = (words[:, :23].astype(np.uint64) * weights).sum(axis=1) + np.uint64(0x9E3779B9)
    return (total & np.uint64(0xFFFFFFFF)).astype(np.uint32) == words[:, 23]


@dataclass(frozen=True)
class LogFile:
    """A loaded log.

    Attributes
    ----------
    path : Path
    header : dict
        The JSON header (``summary`` is None if the run did not end cleanly).
    records : numpy.ndarray
        Structured array, one entry per logged tick (fields and units in
        ``header["fields"]``).
    torn_bytes : int
        Bytes of a partial last record that were ignored (0 for a clean file).
    corrupt : numpy.ndarray
        Indices of records whose checksum does not match.
    """

    path: Path
    header: dict[str, Any]
    records: np.ndarray
    torn_bytes: int = 0
    corrupt: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))

    @property
    def time_s(self) -> np.ndarray:
        """Host time of each tick since the run's time origin [s]."""
        return self.records["host_time_ns"] * 1e-9

    @property
    def summary(self) -> dict[str, Any] | None:
        """The run summary written at a clean close, or None."""
        return self.header.get("summary")


def load(path: str | os.PathLike[str], *, check: bool = True) -> LogFile:
    """Load a log file: header and all whole records (a torn last record is ignored).

    Parameters
    ----------
    path : path-like
    check : bool
        Verify the per-record checksums (fills ``LogFile.corrupt``).
    """
    path = Path(path)
    header = read_header(path)
    _check_layout(header, path)
    try:
        dt = record_dtype(header)
    except (KeyError, TypeError, ValueError) as exc:
        raise LogFormatError(
            f"{path}: header 'fields' must list the record fields (name, type, offset): {exc!r}"
        ) from exc
    size = path.stat().st_size
    payload = max(size - header["header_bytes"], 0)
    count = payload // dt.itemsize
    records = np.fromfile(path, dtype=dt, count=count, offset=header["header_bytes"])
    corrupt = np.flatnonzero(~verify_checksums(records)) if check else np.zeros(0, np.int64)
    return LogFile(path, header, records, payload - count * dt.itemsize, corrupt)


@dataclass(frozen=True)
class LogInfo:
    """What ``hapticrig log info`` prints.

    Attributes
    ----------
    records : int
        Whole records in the file.
    first_time_s, last_time_s : float or None
        Host time of the first and last record [s] (None without records).
    overruns : int
        Deadlines (device clock: reports) without a tick: from the summary of a clean
        run, else the gaps in the tick index (which then also include ring drops).
    dropped : int or None
        Records lost by the writer (ring overflow + failed writes); None if the run
        did not end cleanly (not known).
    clean : bool
        The run ended and the log was closed with a summary.
    reason : str or None
        Why the run ended (summary), None if unknown.
    corrupt : int
        Records with a bad checksum.
    torn_bytes : int
        Size of an ignored partial last record [bytes].
    """

    records: int
    first_time_s: float | None
    last_time_s: float | None
    overruns: int
    dropped: int | None
    clean: bool
    reason: str | None
    corrupt: int
    torn_bytes: int

    def to_dict(self) -> dict[str, Any]:
        """Plain dict (JSON-serialisable)."""
        return dict(self.__dict__)


def info(path: str | os.PathLike[str]) -> LogInfo:
    """Summarise the log at ``path`` (see :class:`LogInfo`)."""
    log = load(path)
    r = log.records
    summary = log.summary
    if summary is not None:
        overruns = int(summary.get("overruns", 0))
        dropped: int | None = int(summary.get("dropped", 0))
        reason = summary.get("reason")
    else:
        # Only intact records count (a corrupt one's tick index is garbage).
        intact = np.ones(r.size, dtype=bool)
        intact[log.corrupt] = False
        ticks = r["tick"].astype(np.int64)
        keep = intact
        if (log.header.get("loop") or {}).get("clock") == "device":
            # Device clock: ticks without a fresh report repeat the next index.
            flags = log.header.get("flags", {})
            if "read_timeout" not in flags or "read_error" not in flags:
                raise LogFormatError(
                    f"{log.path}: header 'flags' lacks read_timeout/read_error, needed to "
                    "count the overruns of a device-clocked run without a summary"
                )
            no_sample = flags["read_timeout"] | flags["read_error"]
            keep = keep & ((r["flags"] & no_sample) == 0)
        ticks = ticks[keep]
        # Each gap in the (increasing) tick index is that many missed deadlines.
        gaps = np.maximum(np.diff(ticks) - 1, 0)
        overruns = int(np.sum(gaps)) + (max(int(ticks[0]), 0) if ticks.size else 0)
        dropped = None
        reason = None
    t = log.time_s
    return LogInfo(
        records=int(r.size),
        first_time_s=float(t[0]) if r.size else None,
        last_time_s=float(t[-1]) if r.size else None,
        overruns=overruns,
        dropped=dropped,
        clean=summary is not None,
        reason=reason,
        corrupt=int(log.corrupt.size),
        torn_bytes=log.torn_bytes,
    )


def _default_output(path: Path, suffix: str) -> Path:
    return path.with_suffix(suffix)


def export_csv(path: str | os.PathLike[str], output: str | os.PathLike[str] | None = None) -> Path:
    """Write the records as CSV: a row of field names (units in the names), one row per tick.

    Integers are written exactly, floats with 17 significant digits (round-trip exact);
    an unmeasured force is ``nan``. Returns the output path (default: ``FILE.csv``).
    """
    log = load(path)
    out = Path(output) if output is not None else _default_output(log.path, ".csv")
    r = log.records
    names = list(r.dtype.names or ())
    fmts = ["%.17g" if r.dtype[name].kind == "f" else "%d" for name in names]
    columns = [r[name] for name in names]
    with out.open("w") as f:
        f.write(",".join(names) + "\n")
        if r.size:
            table = np.empty((r.size, len(names)), dtype=object)
            for j, col in enumerate(columns):
                table[:, j] = col
            np.savetxt(f, table, fmt=fmts, delimiter=",")
    return out


def _json_schema(header: dict[str, Any]) -> dict[str, Any]:
    props: dict[str, Any] = {}
    for f in header["fields"]:
        kind = "number" if f["type"].endswith("f8") else "integer"
        props[f["name"]] = {
            "type": [kind, "null"] if kind == "number" else kind,
            "description": f"{f['description']} [{f['unit']}]",
        }
    return {"title": "hapticrig.Tick", "type": "object", "properties": props}


def export_mcap(path: str | os.PathLike[str], output: str | os.PathLike[str] | None = None) -> Path:
    """Write the records as MCAP (https://mcap.dev), for Foxglove and robotics tooling.

    One JSON message per tick on topic ``/hapticrig/tick`` (schema: JSON Schema built
    from the log's field list, units in the descriptions), stamped with log time =
    the run's UTC start + host time; the full log header is stored as MCAP metadata
    ``hapticrig.header``. NaN (unmeasured force, no velocity estimate) becomes null.
    Returns the output path (default: ``FILE.mcap``).
    """
    from mcap.writer import Writer

    log = load(path)
    out = Path(output) if output is not None else _default_output(log.path, ".mcap")
    header = log.header
    origin_unix_ns = int((header.get("time_origin") or {}).get("unix_ns", 0))
    r = log.records
    names = list(r.dtype.names or ())
    cols = {name: r[name].tolist() for name in names}
    with out.open("wb") as f:
        w = Writer(f)
        w.start(profile="", library="hapticrig")
        schema_id = w.register_schema(
            name="hapticrig.Tick",
            encoding="jsonschema",
            data=json.dumps(_json_schema(header)).encode(),
        )
        channel = w.register_channel(
            topic="/hapticrig/tick", message_encoding="json", schema_id=schema_id
        )
        w.add_metadata("hapticrig.header", {"json": json.dumps(header)})
        for i in range(r.size):
            msg = {}
            for name in names:
                v = cols[name][i]
                msg[name] = None if isinstance(v, float) and v != v else v
            t = origin_unix_ns + int(cols["host_time_ns"][i])
            w.add_message(
                channel_id=channel,
                log_time=t,
                publish_time=t,
                sequence=i % (1 << 32),
                data=json.dumps(msg).encode(),
            )
        w.finish()
    return out
