"""Shared driver of the Python fuzz targets (tests/fuzz/<target>/<target>_fuzzer.py).

A target is a function ``one_input(data: bytes) -> None`` that feeds ``data`` to one
reader of outside files and raises ``FuzzFinding`` (or lets any unexpected exception
escape) when the reader breaks its contract: a malformed file must be refused with
the reader's ``ValueError`` subclass, whose message names the file; a file that is
accepted must satisfy the reader's documented invariants.

Run a target two ways:

``python <target>_fuzzer.py [libFuzzer flags] [corpus dirs]``
    coverage-guided fuzzing with atheris (libFuzzer inside CPython), the reader's
    module instrumented for coverage. Crash inputs are written where
    ``-artifact_prefix`` says; copy them to ``<target>/regressions/``.
``python <target>_fuzzer.py --replay DIR_OR_FILE...``
    runs every input once, without atheris (what the test suite does with the seed
    corpus and the regressions).
"""

from __future__ import annotations

import atexit
import importlib
import os
import sys
import tempfile
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any, TypeVar

__all__ = ["FuzzFinding", "InputFile", "contract_target", "expect_refusal", "inputs", "main"]


class FuzzFinding(AssertionError):
    """The reader broke its contract on this input."""


class InputFile:
    """One reusable scratch file the readers are pointed at (on tmpfs when there is one)."""

    def __init__(self, suffix: str) -> None:
        base = "/dev/shm" if os.path.isdir("/dev/shm") and os.access("/dev/shm", os.W_OK) else None
        fd, name = tempfile.mkstemp(prefix="hapticrig-fuzz-", suffix=suffix, dir=base)
        os.close(fd)
        self.path = Path(name)
        atexit.register(self.remove)

    def write(self, data: bytes) -> Path:
        self.path.write_bytes(data)
        return self.path

    def remove(self) -> None:
        self.path.unlink(missing_ok=True)


def expect_refusal(exc: BaseException, error: type[BaseException], path: Path) -> None:
    """A refusal is fine when it is the reader's own error and names the file."""
    if not isinstance(exc, error):
        raise FuzzFinding(
            f"reader raised {type(exc).__name__} instead of {error.__name__}: {exc!r}"
        ) from exc
    if str(path) not in str(exc):
        raise FuzzFinding(f"{error.__name__} does not name the file: {exc}") from exc


T = TypeVar("T")


def contract_target(
    reader: Callable[[Path], T],
    error: type[BaseException],
    suffix: str,
    check: Callable[[T, bytes], Any],
) -> Callable[[bytes], None]:
    """A ``one_input`` that writes the input to a file named ``*suffix`` and reads it
    with ``reader``: a refusal must be ``error`` naming the file, an accepted result
    must pass ``check(result, data)`` (which raises ``FuzzFinding`` otherwise)."""
    scratch = InputFile(suffix)

    def one_input(data: bytes) -> None:
        path = scratch.write(data)
        try:
            result = reader(path)
        except Exception as exc:  # noqa: BLE001 - the contract says which ones are fine
            expect_refusal(exc, error, path)
            return
        check(result, data)

    return one_input


def inputs(paths: Sequence[str]) -> Iterator[Path]:
    """Every file under the given files and directories, in a stable order."""
    for p in map(Path, paths):
        if p.is_dir():
            yield from sorted(q for q in p.rglob("*") if q.is_file() and q.name != "README.md")
        elif p.is_file():
            yield p
        else:
            raise FileNotFoundError(f"fuzz input '{p}' does not exist")


def replay(one_input: Callable[[bytes], None], paths: Sequence[str]) -> int:
    """Run every input once; print the ones that fail. Returns how many failed."""
    failed = 0
    count = 0
    for p in inputs(paths):
        count += 1
        try:
            one_input(p.read_bytes())
        except Exception as exc:  # noqa: BLE001 - a replay reports every failure
            failed += 1
            print(f"FAIL {p}: {type(exc).__name__}: {exc}", file=sys.stderr)
    print(f"replayed {count} inputs, {failed} failed")
    return failed


def main(
    make_target: Callable[[], Callable[[bytes], None]], also_instrument: Sequence[str] = ()
) -> None:
    """Entry point of a ``<target>_fuzzer.py`` script (see the module docstring).

    Parameters
    ----------
    make_target : callable
        Builds the ``one_input`` function; it imports the reader.
    also_instrument : sequence of str
        Modules besides the ``hapticrig`` package to instrument for coverage when
        fuzzing (e.g. ``tomllib``, which parses for the scene reader).
    """
    argv = sys.argv
    if len(argv) > 1 and argv[1] == "--replay":
        sys.exit(1 if replay(make_target(), argv[2:]) else 0)
    import atheris  # the coverage-guided engine; only needed when fuzzing

    # numpy and scipy stay uninstrumented: they are not what is under test.
    import numpy  # noqa: F401

    # atheris instruments whole top-level packages: all of hapticrig is instrumented,
    # but only the code an input reaches produces coverage.
    with atheris.instrument_imports(include=["hapticrig", *also_instrument]):
        import hapticrig  # noqa: F401

        for name in also_instrument:
            importlib.import_module(name)
    target = make_target()
    atheris.Setup(argv, target)
    atheris.Fuzz()
