"""The per-pass summary database (SQLAlchemy 2 Core): fields, recordings
(one row per MCAP file), passes and map cells. One module past 400 lines on
purpose: the tables, the idempotent writes and the queries are one schema
and change together (a column added is added to all three, and to a migration).

Any SQLAlchemy URL works; a plain path is a SQLite file. SQLite runs in WAL
mode (readers browse while the recorder writes), with foreign keys on and
``synchronous=FULL``: in WAL mode that makes every committed pass durable
across a power cut (``NORMAL`` may lose the last commits, though never the
database). A pass is one commit every few minutes, so FULL costs nothing.

The schema is made and moved on by Alembic migrations (``storage/migrations``);
:func:`open_db` upgrades an older database to the current schema. The rows
are derived data: ``tlog reindex`` rebuilds them from the MCAP files, and
:func:`upsert_session` is idempotent (rows whose values have not changed are
not touched, so ids stay put).
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
from sqlalchemy import (
    BigInteger,
    Column,
    Engine,
    Float,
    ForeignKey,
    Index,
    Integer,
    MetaData,
    String,
    Table,
    Text,
    UniqueConstraint,
    create_engine,
    delete,
    event,
    insert,
    select,
    update,
)
from sqlalchemy.engine import Connection

from processing import fields as pf
from processing.errors import TlogError
from processing.passes import Cell, PassResult, PassSummary
from processing.track import from_wkt

DEFAULT_DB_NAME = "tlog.sqlite"
HEAD = "0007"

metadata = MetaData()

fields_t = Table(
    "field",
    metadata,
    Column("id", Integer, primary_key=True),
    Column("name", String(200), nullable=False, unique=True),
    # from 0005: the field's boundary (``tlog field import``), MULTIPOLYGON WKT in WGS84 ("" for none)
    Column("farm", String(200), nullable=False, server_default=""),
    Column("boundary_wkt", Text, nullable=False, server_default=""),
    Column("boundary_area_ha", Float, nullable=True),
    Column("boundary_source", String(1024), nullable=False, server_default=""),
)

recordings_t = Table(
    "recording",
    metadata,
    Column("id", Integer, primary_key=True),
    Column("path", String(1024), nullable=False, unique=True),
    Column("name", String(255), nullable=False),
    Column("session_id", String(64), nullable=False),
    Column("file_index", Integer, nullable=False),
    Column("tractor", String(100), nullable=False),
    Column("implement", String(100), nullable=False),
    Column("operator", String(100), nullable=False),
    Column("field_id", Integer, ForeignKey("field.id"), nullable=True),
    Column("source", String(100), nullable=False),
    Column("config_identity", String(100), nullable=False),
    Column("start_ns", BigInteger, nullable=True),
    Column("end_ns", BigInteger, nullable=True),
    Index("ix_recording_session", "session_id", "file_index"),
)

_INT_SUMMARY = {"number", "gnss_fixes", "faults", "samples_missing", "samples", "steady_samples"}
_NS = {"t_start_ns", "t_end_ns"}
_TEXT_SUMMARY = {"work_mode": String(32), "fault_names": Text(), "ended_by": String(16), "track_wkt": Text()}


def _summary_columns() -> list[Column[Any]]:
    cols: list[Column[Any]] = []
    for name in PassSummary.__dataclass_fields__:
        if name in _NS:
            cols.append(Column(name, BigInteger, nullable=False))
        elif name in _INT_SUMMARY:
            cols.append(Column(name, Integer, nullable=False))
        elif name in _TEXT_SUMMARY:
            cols.append(Column(name, _TEXT_SUMMARY[name], nullable=False))
        else:
            cols.append(Column(name, Float, nullable=True))
    return cols


_INT_CELL = {"index", "samples", "kept_samples", "fix_quality", "faults_seen"}
_TEXT_CELL = {"depth_source": String(16), "confidence": String(8)}


def _cell_columns() -> list[Column[Any]]:
    cols: list[Column[Any]] = []
    for name in Cell.__dataclass_fields__:
        if name in _NS:
            cols.append(Column(name, BigInteger, nullable=False))
        elif name in _INT_CELL:
            cols.append(Column("cell_index" if name == "index" else name, Integer, nullable=False))
        elif name in _TEXT_CELL:
            cols.append(Column(name, _TEXT_CELL[name], nullable=False))
        else:
            cols.append(Column(name, Float, nullable=True))
    return cols


passes_t = Table(
    "pass",
    metadata,
    Column("id", Integer, primary_key=True),
    Column("session_id", String(64), nullable=False),
    Column("recording_id", Integer, ForeignKey("recording.id", ondelete="CASCADE"), nullable=False),
    Column("end_recording_id", Integer, ForeignKey("recording.id", ondelete="CASCADE"), nullable=False),
    Column("field_id", Integer, ForeignKey("field.id"), nullable=True),
    Column("tractor", String(100), nullable=False),
    *_summary_columns(),
    #: from 0005: the share of the pass's track inside its field's boundary (NULL: no boundary to place it by,
    #: so its field is the name typed at the recording; field_id NULL with a share: outside every boundary)
    Column("field_share", Float, nullable=True),
    UniqueConstraint("session_id", "number", name="uq_pass_session_number"),
    Index("ix_pass_field_start", "field_id", "t_start_ns"),
    Index("ix_pass_start", "t_start_ns"),
    Index("ix_pass_mode", "work_mode"),
)

cells_t = Table(
    "cell",
    metadata,
    Column("id", Integer, primary_key=True),
    Column("pass_id", Integer, ForeignKey("pass.id", ondelete="CASCADE"), nullable=False),
    *_cell_columns(),
    Index("ix_cell_pass", "pass_id", "cell_index"),
)

rolling_radius_t = Table(
    "rolling_radius",
    metadata,
    Column("id", Integer, primary_key=True),
    Column("tractor", String(100), nullable=False),
    Column("session_id", String(64), nullable=False),
    Column("t_ns", BigInteger, nullable=False),
    Column("basis", String(16), nullable=False),
    Column("rear_mm", Float, nullable=False),
    Column("front_mm", Float, nullable=False),
    Column("headlands", Integer, nullable=False),
    Column("rel_std", Float, nullable=True),
    Column("confidence", Float, nullable=False),
    Column("ground_speed", String(16), nullable=False),
    Column("written_utc", String(32), nullable=False),
    Index("ix_rolling_radius_tractor", "tractor", "id"),
    Index("ix_rolling_radius_session", "session_id", "t_ns"),
)

tine_compliance_t = Table(
    "tine_compliance",
    metadata,
    Column("id", Integer, primary_key=True),
    Column("tractor", String(100), nullable=False),
    Column("implement", String(100), nullable=False),
    Column("session_id", String(64), nullable=False),
    Column("t_ns", BigInteger, nullable=False),
    Column("basis", String(16), nullable=False),
    Column("compliance_mm_kn", Float, nullable=False),
    Column("compliance_sd_mm_kn", Float, nullable=False),
    Column("lag_s", Float, nullable=False),
    Column("lag_sd_s", Float, nullable=False),
    Column("taught_s", Float, nullable=False),
    Column("written_utc", String(32), nullable=False),
    Index("ix_tine_compliance_tractor", "tractor", "implement", "id"),
)

SUMMARY_COLUMNS = tuple(PassSummary.__dataclass_fields__)
CELL_COLUMNS = tuple("cell_index" if n == "index" else n for n in Cell.__dataclass_fields__)


class DatabaseError(TlogError, RuntimeError):
    """The summary database cannot be opened or written; says which and why."""


def db_url(db: str | os.PathLike[str]) -> str:
    """A SQLAlchemy URL from ``db``: a URL as given, a path as a SQLite file."""
    s = os.fspath(db)
    if "://" in s:
        return s
    return "sqlite:///" + str(Path(s).expanduser().resolve())


def _sqlite_pragmas(dbapi_conn: Any, _record: Any) -> None:
    cur = dbapi_conn.cursor()
    cur.execute("PRAGMA journal_mode=WAL")
    cur.execute("PRAGMA synchronous=FULL")
    cur.execute("PRAGMA foreign_keys=ON")
    cur.execute("PRAGMA busy_timeout=10000")
    cur.close()


def make_engine(db: str | os.PathLike[str]) -> Engine:
    """An engine for ``db`` (path or URL), SQLite set up as the module says."""
    url = db_url(db)
    if url.startswith("sqlite:///"):
        Path(url[len("sqlite:///") :]).parent.mkdir(parents=True, exist_ok=True)
    engine = create_engine(url)
    if engine.dialect.name == "sqlite":
        event.listen(engine, "connect", _sqlite_pragmas)
    return engine


def migrate(engine: Engine, revision: str = "head") -> None:
    """Bring the schema to ``revision`` with the Alembic migrations."""
    from alembic import command
    from alembic.config import Config as AlembicConfig

    cfg = AlembicConfig()
    cfg.set_main_option("script_location", str(Path(__file__).parent / "migrations"))
    with engine.begin() as conn:
        cfg.attributes["connection"] = conn
        command.upgrade(cfg, revision)


def current_revision(engine: Engine) -> str | None:
    """The schema revision the database is at (None: not made by tlog)."""
    from alembic.runtime.migration import MigrationContext

    with engine.connect() as conn:
        return MigrationContext.configure(conn).get_current_revision()


def open_db(db: str | os.PathLike[str]) -> Engine:
    """Open (and make or upgrade) the summary database."""
    try:
        engine = make_engine(db)
        if current_revision(engine) != HEAD:
            migrate(engine)
    except Exception as exc:
        raise DatabaseError(f"cannot open the summary database {db}: {exc}") from exc
    return engine


# --- writing -------------------------------------------------------------------


@dataclass(frozen=True)
class RecordingInfo:
    """One MCAP file of a session, as the recording table holds it."""

    path: str
    session_id: str
    file_index: int
    tractor: str = ""
    implement: str = ""
    operator: str = ""
    field: str = ""
    source: str = ""
    config_identity: str = ""
    start_ns: int | None = None
    end_ns: int | None = None


def _clean(v: Any) -> Any:
    return None if isinstance(v, float) and not math.isfinite(v) else v


def _summary_row(s: PassSummary) -> dict[str, Any]:
    return {k: _clean(v) for k, v in asdict(s).items()}


def _cell_row(c: Cell, pass_id: int) -> dict[str, Any]:
    d = {("cell_index" if k == "index" else k): _clean(v) for k, v in asdict(c).items()}
    d["pass_id"] = pass_id
    return d


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, float) and isinstance(b, float):
        return a == b or (math.isnan(a) and math.isnan(b))
    return bool(a == b)


def _field_id(conn: Connection, name: str) -> int | None:
    if not name:
        return None
    fid = conn.execute(select(fields_t.c.id).where(fields_t.c.name == name)).scalar()
    if fid is None:
        fid = conn.execute(insert(fields_t).values(name=name)).inserted_primary_key[0]  # type: ignore[index]
    return int(fid)


def _recording_id(conn: Connection, r: RecordingInfo) -> int:
    row = {
        "path": r.path,
        "name": Path(r.path).name,
        "session_id": r.session_id,
        "file_index": r.file_index,
        "tractor": r.tractor,
        "implement": r.implement,
        "operator": r.operator,
        "field_id": _field_id(conn, r.field),
        "source": r.source,
        "config_identity": r.config_identity,
        "start_ns": r.start_ns,
        "end_ns": r.end_ns,
    }
    old = conn.execute(select(recordings_t).where(recordings_t.c.path == r.path)).mappings().first()
    if old is None:
        return int(conn.execute(insert(recordings_t).values(**row)).inserted_primary_key[0])  # type: ignore[index]
    # times only known once the file is finished: keep what is known
    for k in ("start_ns", "end_ns"):
        if row[k] is None:
            row[k] = old[k]
    changed = {k: v for k, v in row.items() if not _same(old[k], v)}
    if changed:
        conn.execute(update(recordings_t).where(recordings_t.c.id == old["id"]).values(**changed))
    return int(old["id"])


@dataclass
class UpsertCounts:
    inserted: int = 0
    updated: int = 0
    unchanged: int = 0
    deleted: int = 0

    def add(self, o: UpsertCounts) -> None:
        self.inserted += o.inserted
        self.updated += o.updated
        self.unchanged += o.unchanged
        self.deleted += o.deleted


def write_pass(
    conn: Connection, start: RecordingInfo, end: RecordingInfo, result: PassResult, counts: UpsertCounts
) -> int:
    """Insert or update one pass and its cells (in the caller's transaction); its id."""
    rid, eid = _recording_id(conn, start), _recording_id(conn, end)
    s = result.summary
    fid, share = place_pass(boundaries(conn), _field_id(conn, start.field), s.track_wkt, s.start_lat_deg,
                            s.start_lon_deg, s.end_lat_deg, s.end_lon_deg)  # fmt: skip
    row = {
        "session_id": start.session_id,
        "recording_id": rid,
        "end_recording_id": eid,
        "field_id": fid,
        "tractor": start.tractor,
        **_summary_row(s),
        "field_share": share,
    }
    old = (
        conn.execute(
            select(passes_t).where((passes_t.c.session_id == start.session_id) & (passes_t.c.number == s.number))
        )
        .mappings()
        .first()
    )
    cells = [_cell_row(c, 0) for c in result.cells]
    if old is not None:
        pid = int(old["id"])
        changed = {k: v for k, v in row.items() if not _same(old[k], v)}
        old_cells = [
            dict(r)
            for r in conn.execute(
                select(*[cells_t.c[n] for n in CELL_COLUMNS]).where(cells_t.c.pass_id == pid).order_by(cells_t.c.id)
            ).mappings()
        ]
        same_cells = len(old_cells) == len(cells) and all(
            all(_same(o[k], c[k]) for k in CELL_COLUMNS) for o, c in zip(old_cells, cells, strict=True)
        )
        if not changed and same_cells:
            counts.unchanged += 1
            return pid
        if changed:
            conn.execute(update(passes_t).where(passes_t.c.id == pid).values(**changed))
        if not same_cells:
            conn.execute(delete(cells_t).where(cells_t.c.pass_id == pid))
            _insert_cells(conn, pid, cells)
        counts.updated += 1
        return pid
    pid = int(conn.execute(insert(passes_t).values(**row)).inserted_primary_key[0])  # type: ignore[index]
    _insert_cells(conn, pid, cells)
    counts.inserted += 1
    return pid


# --- fields: boundaries and where a pass ran -----------------------------------------------------

_BOUNDARIES: dict[tuple[int, str], pf.Boundary] = {}


def boundaries(conn: Connection) -> list[pf.Boundary]:
    """Every field's boundary (those with one), parsed once per text."""
    out = []
    q = select(fields_t.c.id, fields_t.c.boundary_wkt).where(fields_t.c.boundary_wkt != "")
    for fid, text in conn.execute(q):
        key = (int(fid), str(text))
        b = _BOUNDARIES.get(key)
        if b is None:
            if len(_BOUNDARIES) > 256:
                _BOUNDARIES.clear()
            b = _BOUNDARIES[key] = pf.Boundary.from_wkt(int(fid), str(text))
        out.append(b)
    return out


def place_pass(
    bounds: Sequence[pf.Boundary], typed_field_id: int | None, track_wkt: str, lat0: float | None,
    lon0: float | None, lat1: float | None, lon1: float | None,
) -> tuple[int | None, float | None]:
    """(field id, share of the track inside it): by where the pass ran when any field has a boundary (its
    track, else the line from its start to its end; (None, share) outside every boundary), else the typed
    field and no share."""  # fmt: skip
    if not bounds:
        return typed_field_id, None
    line = from_wkt(track_wkt) if track_wkt else np.zeros((0, 2))
    if line.shape[0] < 2:
        pts = [(a, b) for a, b in ((lat0, lon0), (lat1, lon1)) if a is not None and b is not None]
        line = np.array(pts, dtype=np.float64).reshape(-1, 2)
    fid, share = pf.assign(bounds, line[:, 0], line[:, 1])
    return fid, round(share, 6)


@dataclass
class PlaceCounts:
    """What placing every pass by the boundaries did."""

    passes: int = 0
    changed: int = 0
    outside: int = 0
    by_field: dict[str, int] | None = None


def assign_fields(conn: Connection) -> PlaceCounts:
    """Place every pass in the field it ran in (see :func:`place_pass`), in the caller's transaction."""
    bounds = boundaries(conn)
    p, r = passes_t.c, recordings_t.c
    q = select(p.id, p.field_id, p.field_share, p.track_wkt, p.start_lat_deg, p.start_lon_deg, p.end_lat_deg,
               p.end_lon_deg, r.field_id.label("typed")).select_from(
        passes_t.join(recordings_t, p.recording_id == r.id))  # fmt: skip
    names = {int(i): str(n) for i, n in conn.execute(select(fields_t.c.id, fields_t.c.name))}
    out = PlaceCounts(by_field={})
    for row in conn.execute(q).all():
        fid, share = place_pass(bounds, row.typed, row.track_wkt, row.start_lat_deg, row.start_lon_deg,
                                row.end_lat_deg, row.end_lon_deg)  # fmt: skip
        out.passes += 1
        if bounds and fid is None:
            out.outside += 1
        elif fid is not None and out.by_field is not None:
            out.by_field[names.get(fid, "")] = out.by_field.get(names.get(fid, ""), 0) + 1
        if fid != row.field_id or not _same(share, row.field_share):
            conn.execute(update(passes_t).where(p.id == row.id).values(field_id=fid, field_share=share))
            out.changed += 1
    return out


def set_boundary(conn: Connection, name: str, wkt: str, farm: str = "", source: str = "") -> int:
    """Give the field ``name`` (made if new) its boundary (WKT, WGS84); its id. Passes are not placed here:
    :func:`assign_fields` does."""
    text = pf.multipolygon_wkt([pf.parse_boundary(wkt)])
    values = {"boundary_wkt": text, "boundary_area_ha": pf.area_ha(text), "farm": farm, "boundary_source": source}
    fid = conn.execute(select(fields_t.c.id).where(fields_t.c.name == name)).scalar()
    if fid is None:
        return int(conn.execute(insert(fields_t).values(name=name, **values)).inserted_primary_key[0])  # type: ignore[index]
    conn.execute(update(fields_t).where(fields_t.c.id == fid).values(**values))
    return int(fid)


def list_field_rows(engine: Engine) -> list[dict[str, Any]]:
    """Every field row (id, name, farm, boundary, its area and source), by name."""
    with engine.connect() as conn:
        return [dict(r) for r in conn.execute(select(fields_t).order_by(fields_t.c.name)).mappings()]


def _insert_cells(conn: Connection, pid: int, cells: list[dict[str, Any]]) -> None:
    if cells:
        for c in cells:
            c["pass_id"] = pid
        conn.execute(insert(cells_t), cells)


def record_files(conn: Connection, files: Iterable[RecordingInfo]) -> None:
    """Make sure each file has its recording row (a file may hold no pass)."""
    for f in files:
        _recording_id(conn, f)


def session_has_passes(conn: Connection, session_id: str) -> bool:
    q = select(passes_t.c.id).where(passes_t.c.session_id == session_id).limit(1)
    return conn.execute(q).first() is not None


def prune_session(conn: Connection, session_id: str, keep_numbers: Sequence[int]) -> int:
    """Delete the session's passes not in ``keep_numbers`` (a reindex found fewer); how many."""
    q = select(passes_t.c.id).where(passes_t.c.session_id == session_id)
    if keep_numbers:
        q = q.where(passes_t.c.number.not_in(list(keep_numbers)))
    ids = [r[0] for r in conn.execute(q)]
    if ids:
        conn.execute(delete(cells_t).where(cells_t.c.pass_id.in_(ids)))
        conn.execute(delete(passes_t).where(passes_t.c.id.in_(ids)))
    return len(ids)


@contextmanager
def transaction(engine: Engine) -> Iterator[Connection]:
    """One transaction: committed when the block ends, rolled back on error."""
    with engine.begin() as conn:
        yield conn


# --- reading -------------------------------------------------------------------


@dataclass(frozen=True)
class PassFilter:
    field: str | None = None
    since_ns: int | None = None
    until_ns: int | None = None
    mode: str | None = None
    ids: tuple[int, ...] = ()


def _pass_select(f: PassFilter, columns: Sequence[str] | None = None) -> Any:
    cols = [passes_t] if columns is None else [passes_t.c[c] for c in columns if c in passes_t.c]
    q = (
        select(*cols, fields_t.c.name.label("field"), recordings_t.c.name.label("file"))
        .select_from(
            passes_t.outerjoin(fields_t, passes_t.c.field_id == fields_t.c.id).join(
                recordings_t, passes_t.c.recording_id == recordings_t.c.id
            )
        )
        .order_by(passes_t.c.t_start_ns, passes_t.c.id)
    )
    if f.field is not None:
        q = q.where(fields_t.c.name == f.field)
    if f.since_ns is not None:
        q = q.where(passes_t.c.t_start_ns >= f.since_ns)
    if f.until_ns is not None:
        q = q.where(passes_t.c.t_start_ns < f.until_ns)
    if f.mode is not None:
        q = q.where(passes_t.c.work_mode == f.mode)
    if f.ids:
        q = q.where(passes_t.c.id.in_(list(f.ids)))
    return q


_FLOAT_COLUMNS = frozenset(k for k, col in passes_t.c.items() if isinstance(col.type, Float))


def list_passes(
    engine: Engine, f: PassFilter | None = None, columns: Sequence[str] | None = None
) -> list[dict[str, Any]]:
    """Passes with their field and start file, oldest first; only ``columns``
    of the pass table if given (with ``field`` and ``file``). NULL floats as NaN."""
    with engine.connect() as conn:
        res = conn.execute(_pass_select(f or PassFilter(), columns))
        keys = list(res.keys())
        fix = [i for i, k in enumerate(keys) if k in _FLOAT_COLUMNS]
        nan = math.nan
        out = []
        for row in res:
            vals = list(row)
            for i in fix:
                if vals[i] is None:
                    vals[i] = nan
            out.append(dict(zip(keys, vals, strict=True)))
        return out


def cells_for(engine: Engine, pass_ids: Sequence[int]) -> dict[str, np.ndarray]:
    """The cells of the given passes as numpy columns, with ``pass_id``, in
    pass and cell order; NULL floats as NaN."""
    names = ("pass_id", *CELL_COLUMNS)
    rows: list[Any] = []
    if pass_ids:
        with engine.connect() as conn:
            ids = list(pass_ids)
            for i in range(0, len(ids), 500):
                q = (
                    select(*[cells_t.c[n] for n in names])
                    .where(cells_t.c.pass_id.in_(ids[i : i + 500]))
                    .order_by(cells_t.c.pass_id, cells_t.c.cell_index)
                )
                rows += conn.execute(q).all()
    cols = list(zip(*rows, strict=True)) if rows else [() for _ in names]
    out: dict[str, np.ndarray] = {}
    for n, c in zip(names, cols, strict=True):
        kind = cells_t.c[n].type
        if isinstance(kind, (Integer, BigInteger)):
            out[n] = np.array(c, dtype=np.int64)
        elif isinstance(kind, String):
            out[n] = np.array(c, dtype=str) if c else np.zeros(0, dtype=str)
        else:
            out[n] = np.array(c, dtype=np.float64)
    return out


def dump(engine: Engine) -> dict[str, list[tuple[Any, ...]]]:
    """Every row of every table, ordered by id (for comparisons)."""
    out: dict[str, list[tuple[Any, ...]]] = {}
    with engine.connect() as conn:
        for t in (fields_t, recordings_t, passes_t, cells_t):
            out[t.name] = [tuple(r) for r in conn.execute(select(t).order_by(t.c.id))]
    return out


# --- the rolling radius --------------------------------------------------------


@dataclass(frozen=True)
class RadiusRow:
    """A rolling radius slip used from ``t_ns`` (sample clock) of a session on (mm, at static load)."""

    tractor: str
    session_id: str
    t_ns: int
    basis: str  #: configured, stored or calibrated
    rear_mm: float
    front_mm: float
    headlands: int
    rel_std: float
    confidence: float
    ground_speed: str
    written_utc: str = ""


def write_radius(conn: Connection, row: RadiusRow) -> None:
    """One change of the radius slip uses (the time written is now, UTC)."""
    import datetime

    d = {k: _clean(v) for k, v in asdict(row).items()}
    d["written_utc"] = row.written_utc or datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%dT%H:%M:%SZ")
    conn.execute(rolling_radius_t.insert().values(**d))


def _radius(r: Any) -> RadiusRow:
    m = dict(r._mapping)
    m.pop("id", None)
    m["rel_std"] = math.inf if m["rel_std"] is None else m["rel_std"]
    return RadiusRow(**m)


def latest_calibrated_radius(engine: Engine, tractor: str) -> RadiusRow | None:
    """The tractor's latest calibration (None: never calibrated here)."""
    t = rolling_radius_t
    q = select(t).where((t.c.tractor == tractor) & (t.c.basis == "calibrated")).order_by(t.c.id.desc()).limit(1)
    with engine.connect() as conn:
        r = conn.execute(q).first()
    return None if r is None else _radius(r)


def radius_at(engine: Engine, session_id: str, t_ns: int) -> RadiusRow | None:
    """The radius a session's slip used at sample time ``t_ns`` (None: not recorded)."""
    t = rolling_radius_t
    q = (
        select(t)
        .where((t.c.session_id == session_id) & (t.c.t_ns <= t_ns))
        .order_by(t.c.t_ns.desc(), t.c.id.desc())
        .limit(1)
    )
    with engine.connect() as conn:
        r = conn.execute(q).first()
    return None if r is None else _radius(r)


# --- the depth estimator's compliance and climb lag -----------------------------


@dataclass(frozen=True)
class ComplianceRow:
    """The compliance (mm/kN on the lower-link pins) and climb lag (s) the depth estimator held at ``t_ns``
    (sample clock) of a session, with their standard deviations, where they came from (configured, stored
    or learnt) and how long a trusted depth wheel had taught them (s)."""

    tractor: str
    implement: str
    session_id: str
    t_ns: int
    basis: str
    compliance_mm_kn: float
    compliance_sd_mm_kn: float
    lag_s: float
    lag_sd_s: float
    taught_s: float
    written_utc: str = ""


def write_compliance(conn: Connection, row: ComplianceRow) -> None:
    """One compliance the estimator held (the time written is now, UTC)."""
    import datetime

    d = {k: _clean(v) for k, v in asdict(row).items()}
    d["written_utc"] = row.written_utc or datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%dT%H:%M:%SZ")
    conn.execute(tine_compliance_t.insert().values(**d))


def latest_learnt_compliance(engine: Engine, tractor: str, implement: str) -> ComplianceRow | None:
    """The latest compliance learnt beside a trusted depth wheel for this tractor and implement (None: none)."""
    t = tine_compliance_t
    q = (
        select(t)
        .where((t.c.tractor == tractor) & (t.c.implement == implement) & (t.c.basis == "learnt"))
        .order_by(t.c.id.desc())
        .limit(1)
    )
    with engine.connect() as conn:
        r = conn.execute(q).first()
    if r is None:
        return None
    m = dict(r._mapping)
    m.pop("id", None)
    return ComplianceRow(**m)
