"""Shared fixtures. Tests import the installed tlog, never the source tree."""

from __future__ import annotations

from pathlib import Path

import pytest

from processing.config import Config, load_preset

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared"


@pytest.fixture(scope="session")
def preset() -> Config:
    return load_preset("mf8480")


@pytest.fixture(scope="session")
def shared_dir() -> Path:
    """../shared beside the repository (the domain reference and real captures)."""
    if not SHARED.is_dir():
        pytest.skip(f"{SHARED} is absent: the shared reference folder sits beside the repository in CI")
    return SHARED
