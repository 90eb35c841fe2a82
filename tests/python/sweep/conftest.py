"""Shared helpers of the sweep tests: a real Dask cluster on 127.0.0.1 and a
reference computation through ``hapticrig limits``."""

from __future__ import annotations

import contextlib
import json
import os
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

import hapticrig

START_TIMEOUT_S = 90.0


def _package_roots() -> list[str]:
    """Directories that make this test's ``hapticrig`` importable (sources and _core)."""
    return [str(Path(p).parent) for p in hapticrig.__path__]


def _env() -> dict[str, str]:
    env = dict(os.environ)
    parts = _package_roots() + ([env["PYTHONPATH"]] if env.get("PYTHONPATH") else [])
    env["PYTHONPATH"] = os.pathsep.join(parts)
    return env


@contextlib.contextmanager
def dask_processes(tmp: Path, n_workers: int = 2) -> Iterator[str]:
    """Start ``dask scheduler`` and ``n_workers`` ``dask worker`` processes on 127.0.0.1.

    The scheduler picks a free port (``--port 0``) and writes its address to a
    scheduler file; it stops by itself after 5 idle minutes and the workers 60 s
    after losing it, should this process die. Always terminated on exit.
    """
    from distributed import Client

    env = _env()
    sched_file = tmp / "scheduler.json"
    logs = []
    procs: list[subprocess.Popen] = []

    def spawn(args: list[str], name: str) -> None:
        log = open(tmp / f"{name}.log", "w")  # noqa: SIM115 (closed below)
        logs.append(log)
        procs.append(
            subprocess.Popen(
                [sys.executable, "-m", "dask", *args],
                env=env,
                stdout=log,
                stderr=subprocess.STDOUT,
                stdin=subprocess.DEVNULL,
                cwd=tmp,
            )
        )

    def tail(name: str) -> str:
        return (tmp / f"{name}.log").read_text()[-3000:]

    try:
        spawn(
            [
                "scheduler",
                "--host",
                "127.0.0.1",
                "--port",
                "0",
                "--no-dashboard",
                "--scheduler-file",
                str(sched_file),
                "--idle-timeout",
                "300",
            ],
            "scheduler",
        )
        deadline = time.monotonic() + START_TIMEOUT_S
        while not sched_file.is_file():
            if procs[0].poll() is not None:
                pytest.fail(f"dask scheduler exited: {tail('scheduler')}")
            if time.monotonic() > deadline:
                pytest.fail(f"dask scheduler did not start in {START_TIMEOUT_S} s")
            time.sleep(0.2)
        time.sleep(0.2)  # the file is written whole, but give the writer its close
        address = json.loads(sched_file.read_text())["address"]
        assert address.startswith("tcp://127.0.0.1:")
        for i in range(n_workers):
            spawn(
                [
                    "worker",
                    address,
                    "--host",
                    "127.0.0.1",
                    "--nthreads",
                    "1",
                    "--no-nanny",
                    "--no-dashboard",
                    "--death-timeout",
                    "60",
                    "--name",
                    f"w{i}",
                    "--local-directory",
                    str(tmp / f"w{i}"),
                ],
                f"worker{i}",
            )
        with Client(address, timeout=START_TIMEOUT_S) as client:
            try:
                client.wait_for_workers(n_workers, timeout=START_TIMEOUT_S)
            except TimeoutError:
                pytest.fail(f"workers did not join: {tail('worker0')}")
        yield address
    finally:
        for p in reversed(procs):
            if p.poll() is None:
                p.terminate()
        for p in procs:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait(timeout=20)
        for log in logs:
            log.close()


def limits_in_process(capsys, point: dict[str, float], compute) -> dict:
    """The regions of ``hapticrig limits --json`` for one design point (in-process)."""
    from hapticrig import cli

    args = ["limits"]
    for key in ("m", "b", "c", "delta", "T", "td"):
        args += [f"--{key}", repr(float(point[key]))]
    args += ["--regions", ",".join(compute.regions)]
    args += ["--orders", ",".join(str(n) for n in compute.orders)]
    if compute.search == "paper":
        args += ["--grid", "paper"]
    args += ["--B-range", *map(repr, compute.B_range), "--f0-range", *map(repr, compute.f0_range)]
    capsys.readouterr()
    assert cli.main([*args, "--json"]) == 0
    return json.loads(capsys.readouterr().out)["regions"]
