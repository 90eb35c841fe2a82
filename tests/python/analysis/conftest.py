"""Shared fixtures for the analysis tests."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

import hapticrig as hr

sys.path.insert(0, str(Path(__file__).resolve().parent))


@pytest.fixture(scope="session")
def example():
    """The Section III-E display of Table I."""
    return hr.load_model("example")


@pytest.fixture(scope="session")
def phantom():
    return hr.load_model("phantom")


def device(**kw):
    base = dict(m=0.25, b=0.5, c=0.1, delta=5e-5, T=1e-3, td=0.0)
    base.update(kw)
    return hr.DeviceModel(**base)


@pytest.fixture(scope="session")
def make_device():
    return device
