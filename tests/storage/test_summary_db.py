"""The summary database: migrations, SQLite settings, idempotent writes; on
SQLite and on a real PostgreSQL server."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import pytest
from alembic.autogenerate import compare_metadata
from alembic.runtime.migration import MigrationContext
from sqlalchemy import text

from processing.passes import Cell, PassResult, PassSummary
from storage import summary_db as db


def _summary(number: int, **kw: object) -> PassSummary:
    vals: dict[str, object] = {}
    for f in dataclasses.fields(PassSummary):
        if f.type in ("int",):
            vals[f.name] = 0
        elif f.type == "str":
            vals[f.name] = ""
        else:
            vals[f.name] = 1.5
    vals.update(number=number, t_start_ns=10**18 + number * 10**11, t_end_ns=10**18 + number * 10**11 + 9 * 10**10)
    vals.update(work_mode="depth", ended_by="raised", fault_names="", aid_mm_std=math.nan)
    vals.update(kw)
    return PassSummary(**vals)  # type: ignore[arg-type]


def _cell(i: int) -> Cell:
    kinds = {"int": i, "str": "high"}
    vals: dict[str, object] = {f.name: kinds.get(str(f.type), float(i)) for f in dataclasses.fields(Cell)}
    vals.update(index=i, samples=10, t_start_ns=i, t_end_ns=i + 1, roughness_mm=math.nan)
    return Cell(**vals)  # type: ignore[arg-type]


REC = db.RecordingInfo("/data/a.mcap", "s1", 0, "mf8480", "sub-soiler", "jo", "north", "sim", "abc", 1, 2)


def _urls(tmp_path: Path, request: pytest.FixtureRequest) -> str:
    if request.param == "sqlite":
        return str(tmp_path / "t.sqlite")
    return str(request.getfixturevalue("pg_url"))


@pytest.fixture(params=["sqlite", "postgresql"])
def url(tmp_path: Path, request: pytest.FixtureRequest) -> str:
    return _urls(tmp_path, request)


def test_migrations_make_exactly_the_models(url: str) -> None:
    engine = db.open_db(url)
    assert db.current_revision(engine) == db.HEAD
    with engine.connect() as c:
        assert compare_metadata(MigrationContext.configure(c), db.metadata) == []


def test_a_database_made_by_an_older_tlog_opens_and_keeps_its_rows(url: str) -> None:
    engine = db.make_engine(url)
    db.migrate(engine, "0001")
    with engine.begin() as c:
        c.execute(text("INSERT INTO field (id, name) VALUES (1, 'north')"))
        c.execute(
            text(
                "INSERT INTO recording (id, path, name, session_id, file_index, tractor, implement, operator,"
                " field_id, source, config_identity) VALUES (1, '/d/a.mcap', 'a.mcap', 's0', 0, 't', 'i', 'o', 1,"
                " 'sim', 'x')"
            )
        )
        # the columns of revision 0001: 0002 added how a pass ended and its cell size, 0003 the steady state,
        # 0004 the track
        later = ("ended_by", "cell_m", "steady_samples", "steady_distance_m", "track_wkt")
        cols = [f.name for f in dataclasses.fields(PassSummary) if f.name not in later and "_ss_" not in f.name]
        vals = {n: 0 for n in cols} | {"work_mode": "fuel", "fault_names": "", "number": 1, "fx_kn_mean": 30.5}
        c.execute(
            text(
                "INSERT INTO pass (id, session_id, recording_id, end_recording_id, field_id, tractor, "
                + ", ".join(cols)
                + ") VALUES (1, 's0', 1, 1, 1, 't', "
                + ", ".join(f":{n}" for n in cols)
                + ")"
            ),
            vals,
        )
    engine.dispose()
    e2 = db.open_db(url)
    assert db.current_revision(e2) == db.HEAD
    (row,) = db.list_passes(e2)
    assert row["fx_kn_mean"] == 30.5 and row["work_mode"] == "fuel" and row["field"] == "north"
    assert row["ended_by"] == "raised" and row["cell_m"] == 5.0
    assert row["steady_samples"] == 0 and math.isnan(row["fx_kn_ss_mean"])
    assert row["track_wkt"] == ""  # no track until `tlog reindex` rebuilds it from the recording


def test_sqlite_runs_in_wal_with_foreign_keys_and_full_sync(tmp_path: Path) -> None:
    engine = db.open_db(tmp_path / "s.sqlite")
    with engine.connect() as c:
        assert c.execute(text("PRAGMA journal_mode")).scalar() == "wal"
        assert c.execute(text("PRAGMA foreign_keys")).scalar() == 1
        assert c.execute(text("PRAGMA synchronous")).scalar() == 2  # FULL


def test_write_pass_is_idempotent_and_updates_what_changed(url: str) -> None:
    engine = db.open_db(url)
    r1 = PassResult(_summary(1), [_cell(i) for i in range(3)])
    r2 = PassResult(_summary(2), [_cell(i) for i in range(2)])
    counts = db.UpsertCounts()
    with db.transaction(engine) as c:
        for r in (r1, r2):
            db.write_pass(c, REC, REC, r, counts)
    assert counts.inserted == 2
    before = db.dump(engine)
    counts = db.UpsertCounts()
    with db.transaction(engine) as c:
        for r in (r1, r2):
            db.write_pass(c, REC, REC, r, counts)
    assert (counts.unchanged, counts.inserted, counts.updated) == (2, 0, 0)
    assert db.dump(engine) == before
    # a changed value updates the row in place: the id stays
    r1b = PassResult(_summary(1, fx_kn_mean=41.0), r1.cells)
    counts = db.UpsertCounts()
    with db.transaction(engine) as c:
        db.write_pass(c, REC, REC, r1b, counts)
        assert db.prune_session(c, "s1", [1]) == 1
    assert counts.updated == 1
    rows = db.list_passes(engine)
    assert [(r["id"], r["fx_kn_mean"]) for r in rows] == [(1, 41.0)]
    assert math.isnan(rows[0]["aid_mm_std"])  # NULL back as NaN
    assert len(db.cells_for(engine, [1])["pass_id"]) == 3
    assert len(db.cells_for(engine, [2])["pass_id"]) == 0


def test_a_failed_transaction_writes_nothing(url: str) -> None:
    engine = db.open_db(url)
    r = PassResult(_summary(1), [_cell(0)])
    with pytest.raises(RuntimeError), db.transaction(engine) as c:
        db.write_pass(c, REC, REC, r, db.UpsertCounts())
        raise RuntimeError("power cut")
    assert db.list_passes(engine) == []


def test_filters_select_by_field_time_and_mode(url: str) -> None:
    engine = db.open_db(url)
    other = dataclasses.replace(REC, path="/data/b.mcap", session_id="s2", field="south")
    with db.transaction(engine) as c:
        db.write_pass(c, REC, REC, PassResult(_summary(1), []), db.UpsertCounts())
        db.write_pass(c, REC, REC, PassResult(_summary(2, work_mode="fuel"), []), db.UpsertCounts())
        db.write_pass(c, other, other, PassResult(_summary(1), []), db.UpsertCounts())
    F = db.PassFilter
    assert [r["field"] for r in db.list_passes(engine, F(field="south"))] == ["south"]
    assert [r["number"] for r in db.list_passes(engine, F(mode="fuel"))] == [2]
    t2 = 10**18 + 2 * 10**11
    assert [r["number"] for r in db.list_passes(engine, F(field="north", since_ns=t2))] == [2]
    assert [r["number"] for r in db.list_passes(engine, F(field="north", until_ns=t2))] == [1]


def test_a_database_that_cannot_be_opened_says_which_and_why(tmp_path: Path) -> None:
    bad = tmp_path / "not-a-db.sqlite"
    bad.write_bytes(b"this is not sqlite at all" * 100)
    with pytest.raises(db.DatabaseError, match=r"not-a-db\.sqlite"):
        db.open_db(bad)


def test_the_rolling_radius_is_kept_per_tractor_with_its_time_and_confidence(url: str) -> None:
    engine = db.open_db(url)
    rows = [
        db.RadiusRow("t1", "s1", 100, "configured", 1046.5, 740.0, 0, math.inf, 0.0, "ground"),
        db.RadiusRow("t1", "s1", 200, "calibrated", 969.2, 738.1, 1, math.inf, 0.0, "ground"),
        db.RadiusRow("t1", "s1", 300, "calibrated", 969.0, 738.0, 2, 0.0007, 0.93, "ground"),
        db.RadiusRow("t2", "s2", 150, "calibrated", 930.0, 700.0, 3, 0.0004, 0.96, "gnss"),
    ]
    with db.transaction(engine) as c:
        for r in rows:
            db.write_radius(c, r)
    latest = db.latest_calibrated_radius(engine, "t1")
    assert latest is not None and (latest.rear_mm, latest.headlands, latest.confidence) == (969.0, 2, 0.93)
    assert latest.written_utc.endswith("Z") and len(latest.written_utc) == 20
    assert db.latest_calibrated_radius(engine, "t3") is None
    at = db.radius_at(engine, "s1", 250)
    assert at is not None and at.rear_mm == 969.2 and math.isinf(at.rel_std)  # the one in use then
    first = db.radius_at(engine, "s1", 100)
    assert first is not None and first.basis == "configured"
    assert db.radius_at(engine, "s1", 99) is None and db.radius_at(engine, "s9", 10**12) is None


def test_a_recording_starts_from_the_stored_calibration(tmp_path: Path) -> None:
    from logger.agronomy.feed import start_radius
    from processing.config import load_preset

    cfg = load_preset("mf8480")
    path = str(tmp_path / "r.sqlite")
    same, st = start_radius(cfg, path, "t1")
    assert same is cfg and st.basis == "configured" and st.rear_mm == cfg.tractor.rear_static_radius_mm
    with db.transaction(db.open_db(path)) as c:
        db.write_radius(c, db.RadiusRow("t1", "s1", 300, "calibrated", 969.0, 738.0, 3, 0.0004, 0.96, "ground"))
    started, st = start_radius(cfg, path, "t1")
    assert (started.tractor.rear_static_radius_mm, started.tractor.front_static_radius_mm) == (969.0, 738.0)
    # the stored error with the drift since (processing.rolling.STORED_DRIFT_REL) weighs it against the headlands
    from processing.rolling import STORED_DRIFT_REL

    prior = math.hypot(0.0004, STORED_DRIFT_REL)
    assert started.tractor.rolling_radius_rel_std == st.rel_std == pytest.approx(prior)
    assert st.basis == "stored" and st.confidence == pytest.approx(1.0 - 100.0 * prior)
    assert "stored calibration" in st.describe()
    other, st2 = start_radius(cfg, path, "t2")  # another tractor's calibration is not this one's
    assert other is cfg and st2.basis == "configured"


def test_the_tine_compliance_is_kept_per_tractor_and_implement(url: str) -> None:
    engine = db.open_db(url)
    rows = [
        db.ComplianceRow("t1", "ss", "s1", 100, "configured", 0.43, 0.2, 0.0, 1.0, 0.0),
        db.ComplianceRow("t1", "ss", "s1", 200, "learnt", 0.39, 0.012, 0.88, 0.07, 150.0),
        db.ComplianceRow("t1", "ss", "s1", 300, "learnt", 0.40, 0.011, 0.89, 0.06, 300.0),
        db.ComplianceRow("t1", "other", "s2", 400, "learnt", 0.60, 0.02, 0.5, 0.1, 90.0),
        db.ComplianceRow("t1", "ss", "s3", 500, "stored", 0.40, 0.011, 0.89, 0.06, 300.0),
    ]
    with db.transaction(engine) as c:
        for r in rows:
            db.write_compliance(c, r)
    latest = db.latest_learnt_compliance(engine, "t1", "ss")
    assert latest is not None and (latest.compliance_mm_kn, latest.lag_s, latest.taught_s) == (0.40, 0.89, 300.0)
    assert latest.written_utc.endswith("Z")
    other = db.latest_learnt_compliance(engine, "t1", "other")
    assert other is not None and other.compliance_mm_kn == 0.60
    assert db.latest_learnt_compliance(engine, "t2", "ss") is None


def test_a_recording_starts_from_the_stored_compliance(tmp_path: Path) -> None:
    from logger.agronomy.feed import start_compliance
    from processing.config import load_preset

    cfg = load_preset("mf8480")
    path = str(tmp_path / "c.sqlite")
    same, st = start_compliance(cfg, path, "t1")
    assert same is cfg and st.basis == "configured" and st.compliance_mm_kn == cfg.implement.pin_compliance_mm_kn
    with db.transaction(db.open_db(path)) as c:
        db.write_compliance(c, db.ComplianceRow("t1", cfg.implement.name, "s1", 300, "learnt", 0.39, 0.012, 0.88,
                                                0.07, 150.0))  # fmt: skip
        db.write_compliance(c, db.ComplianceRow("t1", "another implement", "s1", 300, "learnt", 0.9, 0.01, 0.1,
                                                0.07, 150.0))  # fmt: skip
    started, st = start_compliance(cfg, path, "t1")
    assert st.basis == "stored" and (st.compliance_mm_kn, st.lag_s) == (0.39, 0.88)
    i = started.implement
    assert (i.pin_compliance_mm_kn, i.pin_compliance_sd_mm_kn, i.tine_lag_s, i.tine_lag_sd_s) == (0.39, 0.012, 0.88,
                                                                                                  0.07)  # fmt: skip
    assert "stored" in st.describe() and "0.39" in st.describe()
    # another tractor: the configured start
    assert start_compliance(cfg, path, "t2")[1].basis == "configured"
