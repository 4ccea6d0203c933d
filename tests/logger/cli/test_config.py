"""`tlog --version`, `tlog config check`, `tlog config show`."""

from __future__ import annotations

import json
from pathlib import Path

from typer.testing import CliRunner

from logger.cli import app
from processing import __version__
from processing.config import parse_config, preset_text

runner = CliRunner()


def test_version() -> None:
    r = runner.invoke(app, ["--version"])
    assert r.exit_code == 0
    assert r.output.strip() == f"tlog {__version__}"


def test_check_ok(tmp_path: Path) -> None:
    f = tmp_path / "tractor.toml"
    f.write_text(preset_text("mf8480"))
    r = runner.invoke(app, ["config", "check", str(f)])
    assert r.exit_code == 0, r.output
    assert "OK" in r.output and "MF 8480" in r.output


def test_check_bad_key_exits_2(tmp_path: Path) -> None:
    f = tmp_path / "bad.toml"
    f.write_text(preset_text("mf8480").replace("h1_mm = 1224.0", "h1_mmm = 1224.0"))
    r = runner.invoke(app, ["config", "check", str(f)])
    assert r.exit_code == 2
    assert str(f) in r.output
    assert "tractor.h1_mmm: unknown key (did you mean 'h1_mm'?)" in r.output
    assert "tractor.h1_mm: missing" in r.output


def test_check_missing_file_exits_2(tmp_path: Path) -> None:
    r = runner.invoke(app, ["config", "check", str(tmp_path / "nope.toml")])
    assert r.exit_code == 2
    assert "no such file" in r.output


def test_show_preset_round_trips() -> None:
    r = runner.invoke(app, ["config", "show", "--preset", "mf8480"])
    assert r.exit_code == 0
    assert parse_config(r.output).identity() == parse_config(preset_text("mf8480")).identity()


def test_show_json() -> None:
    r = runner.invoke(app, ["config", "show", "--format", "json"])
    assert r.exit_code == 0
    data = json.loads(r.output)
    assert data["tractor"]["h3_mm"] == 1334.0
    assert data["sensors"]["LLP"]["calibration"]["kind"] == "kmb"


def test_show_unknown_preset_exits_2() -> None:
    r = runner.invoke(app, ["config", "show", "--preset", "nope"])
    assert r.exit_code == 2
