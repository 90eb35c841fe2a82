"""One version source (python/hapticrig/version.py): pyproject's [project] version, the
same in ``hapticrig --version``, the package and the demo's results."""

from __future__ import annotations

import tomllib
from pathlib import Path

import pytest

import hapticrig
from hapticrig.cli import main
from hapticrig.version import __version__

ROOT = Path(__file__).resolve().parents[2]


def test_the_version_is_pyprojects_everywhere(capsys) -> None:
    with (ROOT / "pyproject.toml").open("rb") as fh:
        expected = tomllib.load(fh)["project"]["version"]
    assert __version__ == expected == hapticrig.__version__
    with pytest.raises(SystemExit):
        main(["--version"])
    assert capsys.readouterr().out.strip() == f"hapticrig {expected}"
