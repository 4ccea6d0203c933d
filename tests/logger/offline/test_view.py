"""`tlog view --out` writes a file the rerun tool accepts, with the layout's entities."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from typer.testing import CliRunner

from logger.cli import app

runner = CliRunner()
RERUN = Path(sys.prefix) / "bin" / "rerun"


def test_view_writes_a_verified_rrd(tmp_path: Path, record_sim) -> None:  # type: ignore[no-untyped-def]
    f = record_sim(tmp_path / "rec", 6, "--fault", "pin_open@2+1")
    rrd = tmp_path / "v.rrd"
    r = runner.invoke(app, ["view", str(f), "--out", str(rrd)])
    assert r.exit_code == 0, r.output
    assert "events" in r.stdout and rrd.stat().st_size > 10_000
    env = {"RERUN_ANALYTICS": "false", "PATH": "/usr/bin:/bin"}
    v = subprocess.run([str(RERUN), "rrd", "verify", str(rrd)], capture_output=True, text=True, env=env)
    assert v.returncode == 0, v.stderr
    stats = subprocess.run([str(RERUN), "rrd", "stats", str(rrd)], capture_output=True, text=True, env=env).stdout
    for entity in (
        "/depth/smoothed_mm",
        "/depth/band_lo_mm",
        "/forces/draught_fx_kn",
        "/slip/rear",
        "/power/drawbar_kw",
        "/fuel/rate_l_h",
        "/valve/command_v",
        "/events",
        "/gnss/track",
        "/gnss/position",
        "/sensors/pins/LLP",
        "/blueprint_panel",
    ):
        assert entity + ":" in stats, entity
    n_events = int(r.stdout.split(" events")[0].split()[-1])
    assert n_events >= 2  # the pin fault raised and cleared


def test_view_errors(tmp_path: Path) -> None:
    junk = tmp_path / "junk.mcap"
    junk.write_text("x")
    r = runner.invoke(app, ["view", str(junk), "--out", str(tmp_path / "j.rrd")])
    assert r.exit_code == 2 and "not an MCAP file" in r.output
    r = runner.invoke(app, ["view", str(tmp_path / "none.mcap")])
    assert r.exit_code == 2 and "no such file" in r.output
