"""The Python fuzz targets of tests/fuzz (scene, gains envelope, loop log readers).

Each target is a libFuzzer harness run by atheris (tests/fuzz/pyfuzz.py). Here every
target's seed corpus and kept regressions (inputs that once broke a reader) are
replayed through the harness's contract checks, and each target is fuzzed for a
bounded time (``HAPTICRIG_FUZZ_TIME_S`` seconds, default 8, fixed seed) from its
corpus. A failure names the crash input written by libFuzzer: fix the reader, then
copy the input to ``tests/fuzz/<target>/regressions/``.
"""

from __future__ import annotations

import importlib.util
import os
import re
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path
from types import ModuleType

import pytest

from hapticrig.envelope import load_envelope
from hapticrig.logfile import load as load_log
from hapticrig.scene import load_scene

FUZZ = Path(__file__).resolve().parents[2] / "fuzz"
# target -> (the reader, the corpus files that are valid files the reader accepts)
TARGETS: dict[str, tuple[Callable[[Path], object], str]] = {
    "scene": (load_scene, "*.toml"),
    "envelope": (load_envelope, "*-gains.json"),
    "log_file": (load_log, "run-*.hrlog"),
}


def _harness(target: str) -> ModuleType:
    path = FUZZ / target / f"{target}_fuzzer.py"
    spec = importlib.util.spec_from_file_location(f"hapticrig_fuzz_{target}", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize("target", sorted(TARGETS))
def test_seed_corpus_holds_valid_files_the_reader_accepts(target: str) -> None:
    """Fuzzing starts from real files: each target's seeds include accepted ones."""
    reader, pattern = TARGETS[target]
    valid = sorted((FUZZ / target / "corpus").glob(pattern))
    assert valid, f"no valid seed files {pattern} in tests/fuzz/{target}/corpus"
    for path in valid:
        reader(path)


@pytest.mark.parametrize("target", sorted(TARGETS))
def test_corpus_and_regressions_keep_the_reader_contract(target: str) -> None:
    """Every kept input is either refused with the reader's error naming the file, or
    accepted with the reader's invariants (the harness raises otherwise)."""
    one_input = _harness(target).make_target()
    files = sorted(
        p
        for sub in ("corpus", "regressions")
        for p in (FUZZ / target / sub).iterdir()
        if p.is_file() and p.name != "README.md"
    )
    regressions = [p for p in files if p.parent.name == "regressions"]
    assert regressions, f"tests/fuzz/{target}/regressions holds the inputs of past findings"
    for path in files:
        one_input(path.read_bytes())


@pytest.mark.parametrize("target", sorted(TARGETS))
def test_bounded_fuzzing_finds_no_contract_violation(target: str, tmp_path: Path) -> None:
    pytest.importorskip("atheris", reason="atheris (libFuzzer for CPython) is a test extra")
    seconds = int(float(os.environ.get("HAPTICRIG_FUZZ_TIME_S", "8")))
    work = tmp_path / "corpus"
    work.mkdir()
    cmd = [
        sys.executable,
        str(FUZZ / target / f"{target}_fuzzer.py"),
        f"-max_total_time={seconds}",
        "-seed=1",
        "-max_len=8192",
        "-timeout=10",
        "-rss_limit_mb=2048",
        "-print_final_stats=1",
        f"-artifact_prefix={tmp_path}/",
    ]
    dictionary = FUZZ / target / f"{target}.dict"
    if dictionary.is_file():
        cmd.append(f"-dict={dictionary}")
    cmd += [str(work), str(FUZZ / target / "corpus")]
    run = subprocess.run(cmd, capture_output=True, text=True, timeout=seconds + 180)
    log = run.stdout + run.stderr
    crashes = sorted(str(p) for p in tmp_path.glob("crash-*"))
    assert run.returncode == 0, (
        f"the {target} fuzzer found an input that breaks the reader's contract "
        f"(kept at {crashes}); fix the reader and copy the input to "
        f"tests/fuzz/{target}/regressions/\n" + log[-4000:]
    )
    done = re.search(r"Done (\d+) runs", log)
    assert done and int(done.group(1)) > 0, f"the fuzzer did not run any input:\n{log[-2000:]}"
