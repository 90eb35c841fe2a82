"""The device model file (``calibration/NAME/model.json``) and its lookup."""

from __future__ import annotations

import os
from pathlib import Path

from ._core import DeviceModel

__all__ = ["calibration_dir", "load_model", "model_names"]


def calibration_dir() -> Path:
    """Directory holding the shipped device models.

    The wheel installs them beside the package; a source checkout uses the
    repository's ``calibration/``. ``HAPTICRIG_CALIBRATION_DIR`` overrides both.
    """
    env = os.environ.get("HAPTICRIG_CALIBRATION_DIR")
    if env:
        return Path(env)
    packaged = Path(__file__).resolve().parent / "calibration"
    if packaged.is_dir():
        return packaged
    return Path(__file__).resolve().parents[2] / "calibration"


def model_names() -> list[str]:
    """Names of the shipped device models (e.g. ``["example", "phantom"]``)."""
    root = calibration_dir()
    return sorted(p.parent.name for p in root.glob("*/model.json"))


def load_model(spec: str | os.PathLike[str]) -> DeviceModel:
    """Load a device model by shipped name (``"phantom"``) or by file path.

    Raises
    ------
    FileNotFoundError
        If ``spec`` is neither a shipped name nor an existing file; the
        message lists the shipped names.
    ValueError
        If the file is malformed; the message names the file and the field.
    """
    text = os.fspath(spec)
    path = Path(text)
    if not path.is_file():
        candidate = calibration_dir() / text / "model.json"
        if candidate.is_file():
            path = candidate
        else:
            names = ", ".join(model_names()) or "(none found)"
            raise FileNotFoundError(
                f"device model '{text}' is neither a file nor a shipped model; "
                f"shipped models: {names}"
            )
    return DeviceModel.load(str(path))
