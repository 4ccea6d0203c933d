"""`tlog view --foxglove`: a recording from before gnss/location, copied whole
with every fix with a position also as foxglove.LocationFix; a new recording
is copied without a second channel."""

from __future__ import annotations

import json
from pathlib import Path

from typer.testing import CliRunner

import schemas
from logger.cli import app
from schemas import pb
from storage.mcap_io import read_messages
from storage.mcap_scan import describe

OLD = Path(__file__).parents[2] / "data" / "pre-issue-16"
runner = CliRunner()


def test_an_old_recording_gets_its_track(tmp_path: Path) -> None:
    src = sorted(OLD.glob("*.mcap"))[0]
    assert not any(c.topic.endswith("gnss/location") for c in describe(src).channels)
    dst = tmp_path / "fox.mcap"
    r = runner.invoke(app, ["view", str(src), "--foxglove", str(dst)])
    assert r.exit_code == 0, r.output
    before = list(read_messages(src))
    after = list(read_messages(dst))
    fixes = [schemas.decode(pb.GnssFix, m.data) for m in before if m.topic.endswith("gnss/data")]
    located = [m for m in after if m.topic.endswith("gnss/location")]
    with_pos = [f for f in fixes if f.fix_quality and not f.flag_bits]
    assert fixes and len(located) == len(with_pos)
    for f, m in zip(with_pos, located, strict=True):
        j = json.loads(m.data)
        assert j["latitude"] == f.lat_deg and j["longitude"] == f.lon_deg
        assert j["timestamp"]["sec"] * 10**9 + j["timestamp"]["nsec"] == f.header.t0_ns
        assert m.schema_name == "foxglove.LocationFix"
    # everything else as it was
    rest = [(m.topic, m.log_time_ns, m.data) for m in after if not m.topic.endswith("gnss/location")]
    assert rest == [(m.topic, m.log_time_ns, m.data) for m in before]
    a, b = describe(src), describe(dst)
    assert a.metadata == b.metadata and {x[0] for x in a.attachments} == {x[0] for x in b.attachments}
    assert b.finalised
    # a second pass over the copy adds nothing
    r2 = runner.invoke(app, ["view", str(dst), "--foxglove", str(tmp_path / "again.mcap")])
    assert r2.exit_code == 0 and "already" in r2.output
    assert sum(m.topic.endswith("gnss/location") for m in read_messages(tmp_path / "again.mcap")) == len(located)


def test_not_an_mcap_is_said_and_nothing_is_left(tmp_path: Path) -> None:
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"not an mcap at all")
    dst = tmp_path / "out.mcap"
    r = runner.invoke(app, ["view", str(junk), "--foxglove", str(dst)])
    assert r.exit_code == 2 and not dst.exists()
