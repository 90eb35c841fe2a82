"""The one version of hapticrig: the installed distribution's, else pyproject.toml's.

``hapticrig --version``, log headers and ``results.json`` read :data:`__version__`
from here. An installed package (wheel or editable) answers through
:mod:`importlib.metadata`; a source tree run with ``PYTHONPATH=python`` and no
install reads ``[project] version`` of the ``pyproject.toml`` beside it.
"""

from __future__ import annotations

import tomllib
from importlib import metadata
from pathlib import Path

__all__ = ["__version__", "version"]


def version() -> str:
    """The package version, e.g. ``"0.1.0"``.

    Raises
    ------
    RuntimeError
        Neither installed nor in a source tree with a ``pyproject.toml``.
    """
    pyproject = Path(__file__).resolve().parents[2] / "pyproject.toml"
    if pyproject.is_file():
        # a source tree: its own pyproject is the truth even if another copy is installed
        with pyproject.open("rb") as fh:
            project = tomllib.load(fh).get("project", {})
        if project.get("name") == "hapticrig" and isinstance(project.get("version"), str):
            return project["version"]
    try:
        return metadata.version("hapticrig")
    except metadata.PackageNotFoundError as exc:
        raise RuntimeError(
            "hapticrig is neither installed nor run from its source tree; "
            "install it with `pip install .` from the repository root"
        ) from exc


__version__ = version()
