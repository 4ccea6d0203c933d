"""``tlog record`` and the depth estimator's compliance: a run with the depth
wheel stores what it taught at each pass's end; the next run on the same
database, without a depth wheel, starts from it (its recording's
configuration carries it, its metadata says which) and verifies bit for bit."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest
from typer.testing import CliRunner

from logger.cli import app
from storage import summary_db as db

#: a long file: the test command starts it first (tests/conftest.py)
pytestmark = pytest.mark.slow

runner = CliRunner()


def _record(out: Path, dbp: Path, cfg: Path, seed: int, *extra: str) -> None:
    r = runner.invoke(app, ["record", "--out", str(out), "--db", str(dbp), "--config", str(cfg), "--seed", str(seed),
                            "--in-process", "--speed", "0", "--no-display", "--no-info", "--log-every", "1000",
                            *extra])  # fmt: skip
    assert r.exit_code == 0, r.output


def _rows(engine) -> list[dict]:  # type: ignore[no-untyped-def, type-arg]
    t = db.tine_compliance_t
    with engine.connect() as c:
        return [dict(r._mapping) for r in c.execute(t.select().order_by(t.c.id))]


def test_the_compliance_learnt_beside_the_wheel_is_where_a_run_without_one_starts(tmp_path: Path) -> None:
    from mcap.reader import make_reader

    from processing.config import config_from_plain, preset_text
    from storage.mcap_io import CONFIG_JSON_ATTACHMENT

    text = preset_text("mf8480")
    with_wheel, without = tmp_path / "wheel.toml", tmp_path / "no-wheel.toml"
    with_wheel.write_text(text)
    without.write_text(re.sub(r"^\[sensors\.AID\]\n(?:[^\[\n].*\n|\n)*", "", text, flags=re.M))
    dbp = tmp_path / "tlog.sqlite"
    _record(tmp_path / "a", dbp, with_wheel, 101, "--passes", "2", "--length", "60")
    engine = db.open_db(dbp)
    rows = _rows(engine)
    assert rows[0]["basis"] == "configured" and rows[0]["compliance_mm_kn"] == 0.43
    learnt = [r for r in rows if r["basis"] == "learnt"]
    assert len(learnt) == 2  # one at each pass's end
    assert learnt[-1]["taught_s"] > learnt[0]["taught_s"] >= 20.0
    assert learnt[-1]["compliance_sd_mm_kn"] < 0.2 and learnt[-1]["lag_sd_s"] < 1.0  # it did learn
    _record(tmp_path / "b", dbp, without, 3, "--passes", "1", "--length", "20", "--duration", "8")
    rows2 = _rows(engine)
    start = rows2[len(rows)]
    assert start["basis"] == "stored" and start["session_id"] != rows[0]["session_id"]
    assert (start["compliance_mm_kn"], start["lag_s"]) == (learnt[-1]["compliance_mm_kn"], learnt[-1]["lag_s"])
    (mcap,) = (tmp_path / "b").glob("*.mcap")
    with mcap.open("rb") as f:
        reader = make_reader(f)
        att = next(a for a in reader.iter_attachments() if a.name == CONFIG_JSON_ATTACHMENT)
    with mcap.open("rb") as f:
        meta = next(m for m in make_reader(f).iter_metadata() if m.name == "tlog.recording")
    imp = config_from_plain(json.loads(att.data)).implement
    assert (imp.pin_compliance_mm_kn, imp.tine_lag_s) == (start["compliance_mm_kn"], start["lag_s"])
    assert "basis=stored" in meta.metadata["tine_compliance"]
    r = runner.invoke(app, ["verify", str(mcap)])
    assert r.exit_code == 0 and "verified: all" in r.stdout, r.output
