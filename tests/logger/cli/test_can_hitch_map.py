"""`tlog can hitch-map`: the calibration drive's stops (the simulated yard
drive, written as a technician would note them) to the fitted map, bad rows
reported by line."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from typer.testing import CliRunner

from fieldsim import SimSpec
from fieldsim.ecu import CALIBRATION_STOPS_PCT, EcuSpec, calibration_drive, position_pct
from logger.cli import app
from processing.hitchmap import HitchMap
from trials.hitchmap import stop_positions

runner = CliRunner()


def test_the_stops_of_a_drive_fit_the_simulators_map(tmp_path: Path, preset) -> None:  # type: ignore[no-untyped-def]
    frames, readings = calibration_drive(preset, SimSpec(seed=43))
    pos = stop_positions(frames, len(CALIBRATION_STOPS_PCT), 4.0)
    rows = [f"{p:.2f},{a:.2f}" for p, a in zip(pos, readings, strict=True)]
    lines = ["position_pct,alpha_deg", *rows, "55,oops", "130,1"]
    csv = tmp_path / "drive.csv"
    csv.write_text("\n".join(lines) + "\n")
    out = tmp_path / "map.json"
    r = runner.invoke(app, ["can", "hitch-map", str(csv), "--out", str(out)])
    assert r.exit_code == 0, r.output
    bad = len(rows) + 2  # line 1 the header, then the stops, then the two bad rows
    assert f"2 row(s) left out (lines {bad}, {bad + 1})" in r.output
    hm = HitchMap.from_plain(json.loads(out.read_text()))
    assert hm.points == len(CALIBRATION_STOPS_PCT)
    lk = preset.linkage
    a = np.linspace(-15.0, 20.0, 36)
    err = hm.alpha_deg(position_pct(a, EcuSpec(), lk.alpha_min_deg, lk.alpha_max_deg)) - a
    assert np.nanmax(np.abs(err)) < 0.35


def test_too_few_stops_fail_with_the_reason(tmp_path: Path) -> None:
    csv = tmp_path / "few.csv"
    csv.write_text("10,20\n50,2\n90,-18\n")
    r = runner.invoke(app, ["can", "hitch-map", str(csv), "--out", str(tmp_path / "m.json")])
    assert r.exit_code == 1 and "at least 6" in r.output and not (tmp_path / "m.json").exists()


def test_the_hitch_node_on_a_bus_without_the_facility_stays_off_and_says_why(tmp_path: Path) -> None:
    import uuid

    hm = HitchMap((25.0, -0.47), 5.0, 95.0)
    m = tmp_path / "map.json"
    m.write_text(json.dumps(hm.as_plain()))
    ch = f"239.74.163.27:{46000 + uuid.uuid4().int % 900}"
    r = runner.invoke(app, ["node", "hitch", "--hitch-map", str(m), "--interface", "tlog_udp", "--channel", ch])
    assert r.exit_code == 1 and "does not offer the rear hitch position command" in r.output
    bad = tmp_path / "bad.json"
    bad.write_text("{}")
    r = runner.invoke(app, ["node", "hitch", "--hitch-map", str(bad), "--interface", "tlog_udp", "--channel", ch])
    assert r.exit_code == 2 and "--hitch-map" in r.output
