"""The office database: the summary database (storage.summary_db) of every
tractor's passes and cells, plus the fleet's ledger.

- ``cell.tractor``: the tractor of every cell (filled by a trigger from its
  pass, whoever writes the rows); ``pass.tractor`` is the summary's own.
- ``pass.sync_digest``: the SHA-256 of the pass as its tractor sent it; the
  sync compares digests, so a pass sent twice is one row, left untouched.
- ``fleet_tractor``: per tractor, when the office first and last heard it,
  its link state, and what it last said was waiting to be synced.
- ``fleet_file``: every recording the office holds per tractor, its copy
  (``live``: recorded at the office from the live stream; ``synced``: a
  byte-identical copy of the tractor's file) and state.
- With PostGIS (PostgreSQL only): ``pass.geom`` (LineString: the pass's
  track, ``pass.track_wkt``; a pass without one, synced by an older tlog and
  not reindexed since, the straight line from its start to its end)
  and ``cell.geom`` (Polygon: the strip the implement worked, the segment
  buffered by half the pass's width with flat ends), SRID 4326, GiST indexes,
  computed by triggers on insert and update, so QGIS opens ``pass`` and
  ``cell`` as layers.

Its migrations are a chain of their own (``storage/migrations_fleet``,
version table ``alembic_version_fleet``) on top of the summary chain.
"""

from __future__ import annotations

import os
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from sqlalchemy import (
    BigInteger,
    Column,
    Connection,
    Engine,
    Integer,
    MetaData,
    String,
    Table,
    UniqueConstraint,
    func,
    insert,
    select,
    text,
    update,
)

from storage import summary_db as sdb

FLEET_HEAD = "f0003"
SRID = 4326

fleet_metadata = MetaData()

tractors_t = Table(
    "fleet_tractor",
    fleet_metadata,
    Column("tractor", String(100), primary_key=True),
    Column("first_seen_ns", BigInteger, nullable=True),
    Column("last_seen_ns", BigInteger, nullable=True),
    Column("link", String(16), nullable=False, server_default="unknown"),
    Column("link_changed_ns", BigInteger, nullable=True),
    Column("link_downs", Integer, nullable=False, server_default="0"),
    Column("live_messages", BigInteger, nullable=False, server_default="0"),
    Column("live_missing", BigInteger, nullable=False, server_default="0"),
    Column("pending_files", Integer, nullable=True),
    Column("pending_bytes", BigInteger, nullable=True),
    Column("pending_passes", Integer, nullable=True),
    Column("reported_ns", BigInteger, nullable=True),
    Column("last_sync_ns", BigInteger, nullable=True),
)

files_t = Table(
    "fleet_file",
    fleet_metadata,
    Column("id", Integer, primary_key=True),
    Column("tractor", String(100), nullable=False),
    Column("name", String(255), nullable=False),
    Column("copy", String(8), nullable=False),
    Column("path", String(1024), nullable=False),
    Column("state", String(16), nullable=False),
    Column("size", BigInteger, nullable=True),
    Column("sha256", String(64), nullable=True),
    Column("session_id", String(64), nullable=True),
    Column("file_index", Integer, nullable=True),
    Column("bytes_done", BigInteger, nullable=False, server_default="0"),
    Column("updated_ns", BigInteger, nullable=False),
    UniqueConstraint("tractor", "copy", "name", name="uq_fleet_file"),
)

_PG_CELL_FN = """
CREATE OR REPLACE FUNCTION tlog_cell_fill() RETURNS trigger AS $$
DECLARE
  w double precision;
  t varchar;
BEGIN
  SELECT p.tractor,
         CASE WHEN p.distance_m > 0 AND p.area_ha IS NOT NULL THEN p.area_ha * 10000.0 / p.distance_m ELSE 3.0 END
    INTO t, w FROM pass p WHERE p.id = NEW.pass_id;
  IF NEW.tractor IS NULL THEN
    NEW.tractor := t;
  END IF;
  {geom}
  RETURN NEW;
END $$ LANGUAGE plpgsql
"""

_PG_CELL_GEOM = """
  IF NEW.lat0_deg IS NOT NULL AND NEW.lon0_deg IS NOT NULL AND NEW.lat1_deg IS NOT NULL
     AND NEW.lon1_deg IS NOT NULL AND (NEW.lat0_deg <> NEW.lat1_deg OR NEW.lon0_deg <> NEW.lon1_deg) THEN
    NEW.geom := ST_SetSRID(ST_Buffer(
        ST_MakeLine(ST_MakePoint(NEW.lon0_deg, NEW.lat0_deg), ST_MakePoint(NEW.lon1_deg, NEW.lat1_deg))::geography,
        COALESCE(w, 3.0) / 2.0, 'endcap=flat join=mitre')::geometry, 4326);
  ELSE
    NEW.geom := NULL;
  END IF;
"""

_PG_PASS_FN = """
CREATE OR REPLACE FUNCTION tlog_pass_geom() RETURNS trigger AS $$
BEGIN
  IF {track} THEN
    NEW.geom := ST_GeomFromText(NEW.track_wkt, 4326);
  ELSIF NEW.start_lat_deg IS NOT NULL AND NEW.start_lon_deg IS NOT NULL
     AND NEW.end_lat_deg IS NOT NULL AND NEW.end_lon_deg IS NOT NULL THEN
    NEW.geom := ST_SetSRID(ST_MakeLine(ST_MakePoint(NEW.start_lon_deg, NEW.start_lat_deg),
                                       ST_MakePoint(NEW.end_lon_deg, NEW.end_lat_deg)), 4326);
  ELSE
    NEW.geom := NULL;
  END IF;
  RETURN NEW;
END $$ LANGUAGE plpgsql
"""
#: from f0002 on the pass's track when it has one (summary revision 0004 on; f0001: never, as the column
#: is not there: PL/pgSQL prepares a branch's statement only when it first runs)
_PG_PASS_TRACK = "NEW.track_wkt LIKE 'LINESTRING(%'"


def postgis_available(conn: Connection) -> bool:
    """Whether the PostgreSQL server has the PostGIS extension to install."""
    if conn.dialect.name != "postgresql":
        return False
    q = text("SELECT 1 FROM pg_available_extensions WHERE name = 'postgis'")
    return conn.execute(q).first() is not None


def office_triggers_ddl(conn: Connection, track: bool = True) -> list[str]:
    """The statements that add the triggers (and, with PostGIS, the geometry
    columns and their indexes); every one may run again (idempotent).
    ``track=False``: the pass geometry as revision f0001 made it (start to end)."""
    if conn.dialect.name == "sqlite":
        return [
            "DROP TRIGGER IF EXISTS tlog_cell_tractor",
            "CREATE TRIGGER tlog_cell_tractor AFTER INSERT ON cell WHEN NEW.tractor IS NULL BEGIN "
            "UPDATE cell SET tractor = (SELECT tractor FROM pass WHERE id = NEW.pass_id) WHERE id = NEW.id; END",
        ]
    if conn.dialect.name != "postgresql":
        return []
    gis = postgis_available(conn)
    out: list[str] = []
    if gis:
        out += [
            "CREATE EXTENSION IF NOT EXISTS postgis",
            f"ALTER TABLE pass ADD COLUMN IF NOT EXISTS geom geometry(LineString, {SRID})",
            f"ALTER TABLE cell ADD COLUMN IF NOT EXISTS geom geometry(Polygon, {SRID})",
            "CREATE INDEX IF NOT EXISTS ix_pass_geom ON pass USING GIST (geom)",
            "CREATE INDEX IF NOT EXISTS ix_cell_geom ON cell USING GIST (geom)",
            _PG_PASS_FN.format(track=_PG_PASS_TRACK if track else "false"),
            "DROP TRIGGER IF EXISTS tlog_pass_geom ON pass",
            "CREATE TRIGGER tlog_pass_geom BEFORE INSERT OR UPDATE ON pass FOR EACH ROW "
            "EXECUTE FUNCTION tlog_pass_geom()",
        ]
    out += [
        _PG_CELL_FN.format(geom=_PG_CELL_GEOM if gis else ""),
        "DROP TRIGGER IF EXISTS tlog_cell_fill ON cell",
        "CREATE TRIGGER tlog_cell_fill BEFORE INSERT OR UPDATE ON cell FOR EACH ROW EXECUTE FUNCTION tlog_cell_fill()",
    ]
    return out


_PG_FIELD_FN = """
CREATE OR REPLACE FUNCTION tlog_field_geom() RETURNS trigger AS $$
BEGIN
  IF NEW.boundary_wkt LIKE 'MULTIPOLYGON%' THEN
    NEW.geom := ST_Multi(ST_GeomFromText(NEW.boundary_wkt, 4326));
  ELSE
    NEW.geom := NULL;
  END IF;
  RETURN NEW;
END $$ LANGUAGE plpgsql
"""


def field_geom_ddl(conn: Connection) -> list[str]:
    """With PostGIS: ``field.geom`` (MultiPolygon, SRID 4326: the boundary) with its GiST index and the
    trigger that fills it from ``field.boundary_wkt`` (summary revision 0005 on); idempotent."""
    if not postgis_available(conn):
        return []
    return [
        "CREATE EXTENSION IF NOT EXISTS postgis",
        f"ALTER TABLE field ADD COLUMN IF NOT EXISTS geom geometry(MultiPolygon, {SRID})",
        "CREATE INDEX IF NOT EXISTS ix_field_geom ON field USING GIST (geom)",
        _PG_FIELD_FN,
        "DROP TRIGGER IF EXISTS tlog_field_geom ON field",
        "CREATE TRIGGER tlog_field_geom BEFORE INSERT OR UPDATE ON field FOR EACH ROW "
        "EXECUTE FUNCTION tlog_field_geom()",
        "UPDATE field SET boundary_wkt = boundary_wkt",
    ]


def migrate_fleet(engine: Engine, revision: str = "head") -> None:
    """Bring the office chain to ``revision`` (the summary chain must be at its head)."""
    from alembic import command
    from alembic.config import Config as AlembicConfig

    cfg = AlembicConfig()
    cfg.set_main_option("script_location", str(Path(__file__).parent / "migrations_fleet"))
    with engine.begin() as conn:
        cfg.attributes["connection"] = conn
        command.upgrade(cfg, revision)


def fleet_revision(engine: Engine) -> str | None:
    from alembic.runtime.migration import MigrationContext

    with engine.connect() as conn:
        ctx = MigrationContext.configure(conn, opts={"version_table": "alembic_version_fleet"})
        return ctx.get_current_revision()


def has_geometry_conn(conn: Connection) -> bool:
    """Whether the database's passes and cells carry PostGIS geometry (on an open connection)."""
    if conn.dialect.name != "postgresql":
        return False
    q = text("SELECT 1 FROM information_schema.columns WHERE table_name = 'cell' AND column_name = 'geom'")
    return conn.execute(q).first() is not None


def has_geometry(engine: Engine) -> bool:
    """Whether the database's passes and cells carry PostGIS geometry."""
    with engine.connect() as conn:
        return has_geometry_conn(conn)


def open_office_db(db: str | os.PathLike[str]) -> Engine:
    """Open (make, upgrade) the office database: the summary schema, then the
    office chain; PostGIS geometry is added the first time it is available."""
    engine = sdb.open_db(db)
    try:
        if fleet_revision(engine) != FLEET_HEAD:
            migrate_fleet(engine)
        elif engine.dialect.name == "postgresql" and not has_geometry(engine):
            with engine.begin() as conn:
                if postgis_available(conn):
                    for stmt in office_triggers_ddl(conn) + field_geom_ddl(conn):
                        conn.execute(text(stmt))
    except Exception as exc:
        raise sdb.DatabaseError(f"cannot make the office tables in {db}: {exc}") from exc
    return engine


# --- the ledger ----------------------------------------------------------------


def _tractor_row(conn: Connection, tractor: str, now_ns: int) -> None:
    """The tractor's row, made if missing (two writers may race for it: the second does nothing)."""
    if conn.execute(select(tractors_t.c.tractor).where(tractors_t.c.tractor == tractor)).first() is not None:
        return
    values = {"tractor": tractor, "first_seen_ns": now_ns, "last_seen_ns": now_ns}
    if conn.dialect.name == "postgresql":
        from sqlalchemy.dialects.postgresql import insert as pg_insert

        conn.execute(pg_insert(tractors_t).values(**values).on_conflict_do_nothing(index_elements=["tractor"]))
    elif conn.dialect.name == "sqlite":
        from sqlalchemy.dialects.sqlite import insert as sqlite_insert

        conn.execute(sqlite_insert(tractors_t).values(**values).on_conflict_do_nothing(index_elements=["tractor"]))
    else:
        conn.execute(insert(tractors_t).values(**values))


def tractor_seen(conn: Connection, tractor: str, now_ns: int, messages: int = 0, missing: int = 0) -> None:
    """The office heard ``tractor`` (``messages`` more live messages, ``missing`` more lost)."""
    _tractor_row(conn, tractor, now_ns)
    conn.execute(
        update(tractors_t)
        .where(tractors_t.c.tractor == tractor)
        .values(
            last_seen_ns=now_ns,
            live_messages=tractors_t.c.live_messages + messages,
            live_missing=tractors_t.c.live_missing + missing,
        )
    )


def tractor_link(conn: Connection, tractor: str, link: str, now_ns: int) -> None:
    """The tractor's link went ``up`` or ``down`` (its liveliness token)."""
    _tractor_row(conn, tractor, now_ns)
    values: dict[str, Any] = {"link": link, "link_changed_ns": now_ns}
    if link == "up":
        values["last_seen_ns"] = now_ns
    else:
        values["link_downs"] = tractors_t.c.link_downs + 1
    conn.execute(update(tractors_t).where(tractors_t.c.tractor == tractor).values(**values))


def tractor_report(
    conn: Connection, tractor: str, now_ns: int, files: int, nbytes: int, passes: int, synced: bool = False
) -> None:
    """What the tractor says is waiting to be synced (after a sync: ``synced``)."""
    _tractor_row(conn, tractor, now_ns)
    values: dict[str, Any] = {
        "pending_files": files,
        "pending_bytes": nbytes,
        "pending_passes": passes,
        "reported_ns": now_ns,
        "last_seen_ns": now_ns,
    }
    if synced:
        values["last_sync_ns"] = now_ns
    conn.execute(update(tractors_t).where(tractors_t.c.tractor == tractor).values(**values))


def record_file(conn: Connection, tractor: str, name: str, copy: str, path: str, state: str, now_ns: int,
                **values: Any) -> None:
    """Insert or update the ledger row of one file the office holds."""
    key = (files_t.c.tractor == tractor) & (files_t.c.copy == copy) & (files_t.c.name == name)
    row = {"path": path, "state": state, "updated_ns": now_ns, **values}
    if conn.execute(select(files_t.c.id).where(key)).first() is None:
        conn.execute(insert(files_t).values(tractor=tractor, name=name, copy=copy, **row))
    else:
        conn.execute(update(files_t).where(key).values(**row))


def files_of(engine: Engine, tractor: str | None = None) -> list[dict[str, Any]]:
    q = select(files_t).order_by(files_t.c.tractor, files_t.c.name, files_t.c.copy)
    if tractor is not None:
        q = q.where(files_t.c.tractor == tractor)
    with engine.connect() as conn:
        return [dict(r) for r in conn.execute(q).mappings()]


def tractors(engine: Engine) -> list[dict[str, Any]]:
    """Every tractor the office knows, with its newest pass (start time, number) and counts."""
    p = sdb.passes_t
    newest = (
        select(p.c.tractor, func.max(p.c.t_end_ns).label("newest_pass_end_ns"), func.count().label("passes"))
        .group_by(p.c.tractor)
        .subquery()
    )
    nfiles = (
        select(files_t.c.tractor, func.count().label("files"))
        .where(files_t.c.state == "complete")
        .group_by(files_t.c.tractor)
        .subquery()
    )
    q = (
        select(tractors_t, newest.c.newest_pass_end_ns, newest.c.passes, nfiles.c.files)
        .select_from(
            tractors_t.outerjoin(newest, newest.c.tractor == tractors_t.c.tractor).outerjoin(
                nfiles, nfiles.c.tractor == tractors_t.c.tractor
            )
        )
        .order_by(tractors_t.c.tractor)
    )
    with engine.connect() as conn:
        return [dict(r) for r in conn.execute(q).mappings()]


@dataclass
class TractorStatus:
    """What the office knows of one tractor (``tlog fleet status``'s row; times in ns, UTC)."""

    tractor: str
    link: str
    last_seen_ns: int | None
    link_downs: int
    pending_files: int | None
    pending_bytes: int | None
    pending_passes: int | None
    reported_ns: int | None
    last_sync_ns: int | None
    passes: int
    newest_pass_end_ns: int | None
    files: int
    live_messages: int
    live_missing: int
    #: what the tractor answered just now (None: it did not, or no session was given)
    answer: dict[str, Any] | None = None

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


def tractor_statuses(engine: Engine) -> list[TractorStatus]:
    """Every tractor the office knows, as its database has it (no tractor asked)."""
    out = []
    for r in tractors(engine):
        out.append(TractorStatus(
            tractor=r["tractor"], link=r.get("link") or "unknown", last_seen_ns=r.get("last_seen_ns"),
            link_downs=int(r.get("link_downs") or 0), pending_files=r.get("pending_files"),
            pending_bytes=r.get("pending_bytes"), pending_passes=r.get("pending_passes"),
            reported_ns=r.get("reported_ns"), last_sync_ns=r.get("last_sync_ns"), passes=int(r.get("passes") or 0),
            newest_pass_end_ns=r.get("newest_pass_end_ns"), files=int(r.get("files") or 0),
            live_messages=int(r.get("live_messages") or 0), live_missing=int(r.get("live_missing") or 0),
        ))  # fmt: skip
    return out


def is_office(engine: Engine) -> bool:
    """Whether the database is an office database (it has the fleet's ledger)."""
    from sqlalchemy import inspect

    return tractors_t.name in inspect(engine).get_table_names()


def pass_digests(conn: Connection, tractor: str) -> dict[str, str]:
    """``session_id:number`` -> sync digest of the tractor's passes at the office."""
    q = text("SELECT session_id, number, sync_digest FROM pass WHERE tractor = :t")
    return {f"{s}:{n}": d or "" for s, n, d in conn.execute(q, {"t": tractor})}


def set_pass_digest(conn: Connection, pass_id: int, digest: str) -> None:
    conn.execute(text("UPDATE pass SET sync_digest = :d WHERE id = :i"), {"d": digest, "i": pass_id})
