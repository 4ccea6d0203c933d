"""``tlog record`` and the rolling radius: the first run on a database slips
on the configured radius until its first headland, then on the calibrated
one, and stores each change; the next run on the same database starts from
the stored calibration; ``tlog passes show`` says which radius and which
ground speed each pass's slip used. (The simulator's tyres are its own: tlog
is configured 8 % above them.)"""

from __future__ import annotations

import json
import re
from pathlib import Path

from typer.testing import CliRunner

from logger.cli import app
from storage import summary_db as db

runner = CliRunner()


def _record(out: Path, dbp: Path, cfg: Path, seed: int, *extra: str) -> None:
    r = runner.invoke(app, ["record", "--out", str(out), "--db", str(dbp), "--config", str(cfg), "--seed", str(seed),
                            "--in-process", "--speed", "0", "--no-display", "--no-info", "--log-every", "1000",
                            *extra])  # fmt: skip
    assert r.exit_code == 0, r.output


def test_the_radius_is_calibrated_stored_and_the_next_run_starts_from_it(tmp_path: Path) -> None:
    from fieldsim import SimSpec
    from processing.config import preset_text

    true_mm = SimSpec().tyres.rear_rolling_radius_mm  # only to configure tlog wrong against it
    cfg = tmp_path / "wrong.toml"
    cfg.write_text(re.sub(r"^rear_static_radius_mm = [0-9.]+", f"rear_static_radius_mm = {1.08 * true_mm:.1f}",
                          preset_text("mf8480"), flags=re.M))  # fmt: skip
    dbp = tmp_path / "tlog.sqlite"
    _record(tmp_path / "a", dbp, cfg, 61, "--passes", "2", "--length", "25")
    engine = db.open_db(dbp)
    with engine.connect() as c:
        rows = [dict(r._mapping) for r in c.execute(db.rolling_radius_t.select().order_by(db.rolling_radius_t.c.id))]
    assert rows[0]["basis"] == "configured" and rows[0]["rear_mm"] == round(1.08 * true_mm, 1)
    cal = [r for r in rows[1:] if r["basis"] == "calibrated"]
    assert len(cal) >= 2 and abs(cal[-1]["rear_mm"] / true_mm - 1.0) < 0.003
    assert cal[-1]["headlands"] == len(cal) and cal[-1]["confidence"] > 0.5 and cal[-1]["ground_speed"] == "ground"
    # each pass says what its slip used: the calibrated radius (the lead-in was the first headland), the radar
    show = runner.invoke(app, ["passes", "show", "1", "--db", str(dbp), "--format", "json"])
    assert show.exit_code == 0, show.output
    (p1,) = json.loads(show.stdout)
    assert "calibrated on" in p1["slip_basis"] and "ground speed: radar/ground wheel" in p1["slip_basis"]
    assert f"rear {cal[0]['rear_mm']:.1f} mm" in p1["slip_basis"] or f"rear {cal[1]['rear_mm']:.1f} mm" in p1[
        "slip_basis"]  # fmt: skip
    # the next run on the same database starts from the stored calibration, and its recording says so
    _record(tmp_path / "b", dbp, cfg, 62, "--passes", "1", "--length", "20", "--duration", "6")
    with engine.connect() as c:
        rows2 = [dict(r._mapping) for r in c.execute(db.rolling_radius_t.select().order_by(db.rolling_radius_t.c.id))]
    start = rows2[len(rows)]
    assert start["basis"] == "stored" and start["session_id"] != rows[0]["session_id"]
    assert (start["rear_mm"], start["front_mm"]) == (cal[-1]["rear_mm"], cal[-1]["front_mm"])
    from processing.config import config_from_plain
    from storage.mcap_io import CONFIG_JSON_ATTACHMENT

    (mcap,) = (tmp_path / "b").glob("*.mcap")
    from mcap.reader import make_reader

    with mcap.open("rb") as f:
        att = next(a for a in make_reader(f).iter_attachments() if a.name == CONFIG_JSON_ATTACHMENT)
    assert config_from_plain(json.loads(att.data)).tractor.rear_static_radius_mm == cal[-1]["rear_mm"]


def test_record_processes_starts_from_the_stored_calibration(tmp_path: Path) -> None:
    # `tlog record --processes`: the controller and the recorder are processes of their own; both start from
    # the tractor's latest calibration in the recorder's database, and the recording verifies bit for bit
    import subprocess
    import sys

    from logger.offline.verify import recording_config
    from processing.config import load_preset

    cfg = load_preset("mf8480")
    stored = cfg.tractor.rear_static_radius_mm * 1.05  # not the configured radius: which one slip used shows
    out = tmp_path / "p"
    dbp = out / "tlog.sqlite"
    with db.transaction(db.open_db(dbp)) as c:
        db.write_radius(c, db.RadiusRow("mf8480", "s0", 1, "calibrated", stored, 741.5, 4, 0.0005, 0.95, "ground"))
    cmd = [sys.executable, "-P", "-m", "logger.cli", "record", "--processes", "--out", str(out), "--speed", "4",
           "--passes", "1", "--length", "20", "--no-display", "--no-info", "--no-fsync",
           "--min-free", "0", "--log-every", "1000"]  # fmt: skip
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=240)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "(stored calibration)" in (out / "nodes" / "controller.log").read_text()
    files = sorted(out.glob("*.mcap"))
    assert files and recording_config(files[0]).tractor.rear_static_radius_mm == stored
    engine = db.open_db(dbp)
    with engine.connect() as c:
        rows = [dict(x._mapping) for x in c.execute(db.rolling_radius_t.select().order_by(db.rolling_radius_t.c.id))]
    assert rows[1]["basis"] == "stored" and rows[1]["rear_mm"] == stored and rows[1]["session_id"] != "s0"
    v = runner.invoke(app, ["verify", *map(str, files)])
    assert v.exit_code == 0, v.output
