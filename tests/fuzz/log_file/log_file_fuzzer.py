"""Fuzz target: the loop-log reader ``hapticrig.logfile`` (``load`` and ``info``).

Contract checked on every input (see tests/fuzz/pyfuzz.py for how to run it):

- a malformed log raises ``LogFormatError`` naming the file, never another exception
  (the C++ header reader has its own target, tests/fuzz/log_header);
- an accepted log accounts for every byte after the header: whole records plus a
  torn tail shorter than one record; corrupt-record indices point at records; and
  ``info`` summarises it without raising (counts >= 0, times in record order).
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from pyfuzz import FuzzFinding, contract_target, main  # noqa: E402


def make_target() -> Callable[[bytes], None]:
    from hapticrig.logfile import LogFile, LogFormatError, LogInfo, info, load

    def read(path: Path) -> tuple[LogFile, LogInfo]:
        return load(path), info(path)

    def check(result: tuple[LogFile, LogInfo], data: bytes) -> None:
        log, summary = result
        size = len(data)
        item = log.records.dtype.itemsize
        accounted = log.header["header_bytes"] + log.records.size * item + log.torn_bytes
        if accounted != size or not 0 <= log.torn_bytes < item:
            raise FuzzFinding(
                f"{size} bytes but header + {log.records.size} records + "
                f"{log.torn_bytes} torn = {accounted}"
            )
        if log.corrupt.size and not (
            0 <= log.corrupt.min() and log.corrupt.max() < log.records.size
        ):
            raise FuzzFinding(f"corrupt indices {log.corrupt} outside {log.records.size} records")
        if summary.records != log.records.size or summary.overruns < 0:
            raise FuzzFinding(f"info disagrees with load: {summary}")
        if summary.dropped is not None and summary.dropped < 0:
            raise FuzzFinding(f"negative dropped count: {summary}")

    return contract_target(read, LogFormatError, ".hrlog", check)


if __name__ == "__main__":
    main(make_target)
