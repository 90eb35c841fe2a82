"""The layer contract of python/hapticrig (pyproject.toml [tool.importlinter]): it holds
for the package, and it is not vacuous: an upward import or an import cycle breaks it,
and the report names the modules."""

from __future__ import annotations

import importlib.util
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
LINT = shutil.which("lint-imports", path=os.path.dirname(sys.executable))


def _lint(package_parent: Path, cwd: Path) -> subprocess.CompletedProcess[str]:
    assert LINT, "import-linter is a test extra: pip install '.[test]'"
    # lint-imports reads sources only: no _core, so no sanitizer preload (.ci/sanitize) either
    env = {k: v for k, v in os.environ.items() if k != "LD_PRELOAD"}
    env["PYTHONPATH"] = str(package_parent)
    return subprocess.run(
        [LINT, "--no-cache"], cwd=cwd, env=env, capture_output=True, text=True, timeout=120
    )


def _copy(tmp_path: Path) -> Path:
    """The package's Python sources (without _core) and the contract, in a scratch tree."""
    spec = importlib.util.find_spec("hapticrig")  # the sources CI tests, not imported
    assert spec is not None and spec.submodule_search_locations
    src = Path(next(iter(spec.submodule_search_locations))).resolve()
    dst = tmp_path / "src" / "hapticrig"
    shutil.copytree(src, dst, ignore=shutil.ignore_patterns("*.so", "__pycache__", "calibration"))
    shutil.copy(ROOT / "pyproject.toml", tmp_path / "pyproject.toml")
    return dst


def test_the_package_keeps_its_layer_and_acyclic_contracts(tmp_path) -> None:
    pkg = _copy(tmp_path)
    done = _lint(pkg.parent, tmp_path)
    assert done.returncode == 0, done.stdout + done.stderr
    assert "Contracts: 2 kept, 0 broken." in done.stdout


@pytest.mark.parametrize(
    ("module", "line", "expected"),
    [
        # analysis (Sections III-V) must not reach up into the report
        (
            "analysis/region_limits.py",
            "from ..report import page  # noqa\n",
            "hapticrig.analysis is not allowed to import hapticrig.report",
        ),
        # two siblings of one layer importing each other: a cycle
        (
            "device.py",
            "from . import sim  # noqa\n",
            "No import cycles in hapticrig (between the children of any package) BROKEN",
        ),
    ],
)
def test_an_upward_import_or_a_cycle_breaks_the_contract(tmp_path, module, line, expected) -> None:
    pkg = _copy(tmp_path)
    path = pkg / module
    path.write_text(path.read_text() + line)
    done = _lint(pkg.parent, tmp_path)
    assert done.returncode != 0
    assert expected in done.stdout, done.stdout
