"""tlog is tested as installed: the packages come from site-packages."""

from __future__ import annotations

import importlib
import importlib.resources
import shutil
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("name", ["logger", "processing", "storage", "schemas"])
def test_package_imports_from_installed_location(name: str) -> None:
    mod = importlib.import_module(name)
    path = Path(mod.__file__ or "").resolve()
    assert "site-packages" in path.parts, f"{name} imported from {path}, not the installed package"
    assert REPO not in path.parents or ".venv" in path.parts
    assert (path.parent / "py.typed").exists()


def test_package_data_is_installed() -> None:
    presets = importlib.resources.files("processing") / "presets" / "mf8480.toml"
    assert presets.is_file()
    proto = importlib.resources.files("schemas") / "proto" / "tlog" / "v1" / "messages.proto"
    assert proto.is_file()


def test_tlog_command_is_in_the_environment() -> None:
    exe = Path(sys.prefix) / "bin" / "tlog"
    assert exe.exists() or shutil.which("tlog")
