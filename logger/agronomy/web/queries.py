"""What the web API reads from the summary database: fields, sessions,
passes (filtered, sorted, paged) and cells, as plain rows (NaN and NULL as
None, ready for JSON).

Field id 0 stands for the passes recorded without a field name (their
``field_id`` is NULL).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from datetime import UTC, datetime
from typing import Any

import numpy as np
from sqlalchemy import BigInteger, Engine, Float, Integer, and_, func, select
from sqlalchemy.sql import ColumnElement

from processing.fields import CALENDAR_YEAR, SeasonRule
from processing.track import from_wkt
from storage.summary_db import CELL_COLUMNS, cells_t, fields_t, passes_t, recordings_t

#: field id of "no field" (passes recorded without --field)
NO_FIELD = 0

#: the pass list's columns (the full summary comes with one pass)
LIST_COLUMNS: tuple[str, ...] = (
    "id",
    "session_id",
    "tractor",
    "number",
    "t_start_ns",
    "t_end_ns",
    "duration_s",
    "distance_m",
    "area_ha",
    "speed_mean_m_s",
    "work_mode",
    "set_depth_mm",
    "depth_mm_mean",
    "aid_mm_mean",
    "fx_kn_mean",
    "slip_rear_mean",
    "fuel_l_ha",
    "in_band_share",
    "soil_resistance_kn",
    "specific_draught_kn_m",
    "faults",
    "gnss_fixes",
    "ended_by",
    "recording_id",
    "field_id",
)

#: columns a pass list can be sorted by (besides ``field``)
SORT_COLUMNS: tuple[str, ...] = tuple(c for c in LIST_COLUMNS if c not in ("session_id", "recording_id", "field_id"))

_FLOATS = frozenset(k for k, c in passes_t.c.items() if isinstance(c.type, Float))


def iso(t_ns: int | None) -> str | None:
    """UTC ISO 8601 of a time in ns (millisecond resolution), or None."""
    if t_ns is None:
        return None
    return datetime.fromtimestamp(t_ns / 1e9, UTC).isoformat(timespec="milliseconds").replace("+00:00", "Z")


def plain(v: Any) -> Any:
    """A value ready for JSON: NaN/inf as None, numpy scalars as Python ones."""
    if isinstance(v, float):
        return v if math.isfinite(v) else None
    if isinstance(v, np.floating):
        f = float(v)
        return f if math.isfinite(f) else None
    if isinstance(v, np.integer):
        return int(v)
    return v


@dataclass(frozen=True)
class PassQuery:
    """The pass list's filters, sort and page."""

    field_id: int | None = None
    field: str | None = None
    since_ns: int | None = None
    until_ns: int | None = None
    mode: str | None = None
    #: recording ids whose hitch matched (None: no hitch filter)
    recording_ids: tuple[int, ...] | None = None
    set_depth_min_mm: float | None = None
    set_depth_max_mm: float | None = None
    depth_min_mm: float | None = None
    depth_max_mm: float | None = None
    in_band_min: float | None = None
    ids: tuple[int, ...] = ()
    session_id: str | None = None
    tractor: str | None = None
    sort: str = "t_start_ns"
    descending: bool = False
    limit: int = 100
    offset: int = 0


def _field_clause(field_id: int | None) -> ColumnElement[bool] | None:
    if field_id is None:
        return None
    if field_id == NO_FIELD:
        return passes_t.c.field_id.is_(None)
    return passes_t.c.field_id == field_id


def _where(q: PassQuery) -> list[ColumnElement[bool]]:
    c = passes_t.c
    w: list[ColumnElement[bool]] = []
    fc = _field_clause(q.field_id)
    if fc is not None:
        w.append(fc)
    if q.field is not None:
        w.append(fields_t.c.name == q.field)
    if q.since_ns is not None:
        w.append(c.t_start_ns >= q.since_ns)
    if q.until_ns is not None:
        w.append(c.t_start_ns < q.until_ns)
    if q.mode is not None:
        w.append(c.work_mode == q.mode)
    if q.recording_ids is not None:
        w.append(c.recording_id.in_(list(q.recording_ids)))
    if q.set_depth_min_mm is not None:
        w.append(c.set_depth_mm >= q.set_depth_min_mm)
    if q.set_depth_max_mm is not None:
        w.append(c.set_depth_mm <= q.set_depth_max_mm)
    if q.depth_min_mm is not None:
        w.append(c.depth_mm_mean >= q.depth_min_mm)
    if q.depth_max_mm is not None:
        w.append(c.depth_mm_mean <= q.depth_max_mm)
    if q.in_band_min is not None:
        w.append(c.in_band_share >= q.in_band_min)
    if q.ids:
        w.append(c.id.in_(list(q.ids)))
    if q.session_id is not None:
        w.append(c.session_id == q.session_id)
    if q.tractor is not None:
        w.append(c.tractor == q.tractor)
    return w


def _joined() -> Any:
    return passes_t.outerjoin(fields_t, passes_t.c.field_id == fields_t.c.id).join(
        recordings_t, passes_t.c.recording_id == recordings_t.c.id
    )


def _rows(res: Any) -> list[dict[str, Any]]:
    keys = list(res.keys())
    fix = [i for i, k in enumerate(keys) if k in _FLOATS]
    out = []
    for row in res:
        vals = list(row)
        for i in fix:
            v = vals[i]
            if v is not None and not math.isfinite(v):
                vals[i] = None
        out.append(dict(zip(keys, vals, strict=True)))
    return out


def list_passes(engine: Engine, q: PassQuery) -> tuple[int, list[dict[str, Any]]]:
    """(how many match, the page of them) with the list's columns, ``field`` and ``file``."""
    where = _where(q)
    cols = [passes_t.c[k] for k in LIST_COLUMNS]
    base = select(*cols, fields_t.c.name.label("field"), recordings_t.c.name.label("file")).select_from(_joined())
    # every pass has its recording (a foreign key, NOT NULL): the count needs the field only when filtered by name
    counted = passes_t.outerjoin(fields_t, passes_t.c.field_id == fields_t.c.id) if q.field is not None else passes_t
    count = select(func.count()).select_from(counted)
    if where:
        base = base.where(and_(*where))
        count = count.where(and_(*where))
    key: Any = fields_t.c.name if q.sort == "field" else passes_t.c[q.sort]
    order = [key.desc() if q.descending else key.asc(), passes_t.c.id.desc() if q.descending else passes_t.c.id]
    base = base.order_by(*order).limit(q.limit).offset(q.offset)
    with engine.connect() as conn:
        total = int(conn.execute(count).scalar() or 0)
        rows = _rows(conn.execute(base)) if total else []
    for r in rows:
        r["field_id"] = r.get("field_id") or NO_FIELD
        r["start_utc"] = iso(r["t_start_ns"])
    return total, rows


def get_passes(engine: Engine, ids: Sequence[int]) -> dict[int, dict[str, Any]]:
    """The full rows of the given passes by id (absent ids left out)."""
    if not ids:
        return {}
    q = (
        select(
            passes_t,
            fields_t.c.name.label("field"),
            recordings_t.c.name.label("file"),
            recordings_t.c.operator,
            recordings_t.c.implement,
            recordings_t.c.source,
        )
        .select_from(_joined())
        .where(passes_t.c.id.in_(list(ids)))
    )
    with engine.connect() as conn:
        rows = _rows(conn.execute(q))
    out = {}
    for r in rows:
        r["field_id"] = r.get("field_id") or NO_FIELD
        r["start_utc"] = iso(r["t_start_ns"])
        r["end_utc"] = iso(r["t_end_ns"])
        out[int(r["id"])] = r
    return out


def field_seasons(engine: Engine, rule: SeasonRule = CALENDAR_YEAR) -> dict[int, list[dict[str, Any]]]:
    """Per field id (:data:`NO_FIELD`: passes in none) its seasons, oldest first: the season, its passes,
    their worked area (ha), first and last pass."""
    p = passes_t.c
    out: dict[int, dict[int, dict[str, Any]]] = {}
    with engine.connect() as conn:
        for fid, t0, t1, area in conn.execute(select(p.field_id, p.t_start_ns, p.t_end_ns, p.area_ha)):
            k = NO_FIELD if fid is None else int(fid)
            season = rule.season(int(t0))
            s = out.setdefault(k, {}).setdefault(season, {"season": season, "passes": 0, "worked_area_ha": 0.0,
                                                          "first_ns": t0, "last_ns": t1})  # fmt: skip
            s["passes"] += 1
            if area is not None and math.isfinite(area):
                s["worked_area_ha"] += float(area)
            s["first_ns"], s["last_ns"] = min(s["first_ns"], t0), max(s["last_ns"], t1)
    res: dict[int, list[dict[str, Any]]] = {}
    for k, by in out.items():
        rows = []
        for season in sorted(by):
            s = by[season]
            a, b = rule.bounds_ns(season)
            rows.append({"season": season, "passes": s["passes"], "worked_area_ha": s["worked_area_ha"],
                         "first_utc": iso(s["first_ns"]), "last_utc": iso(s["last_ns"]), "start_utc": iso(a),
                         "end_utc": iso(b)})  # fmt: skip
        res[k] = rows
    return res


def boundary_of(engine: Engine, field_id: int) -> str:
    """The field's boundary (MULTIPOLYGON WKT, WGS84), "" for none."""
    if field_id == NO_FIELD:
        return ""
    with engine.connect() as conn:
        v = conn.execute(select(fields_t.c.boundary_wkt).where(fields_t.c.id == field_id)).scalar()
    return str(v or "")


def list_fields(engine: Engine, rule: SeasonRule | None = None) -> list[dict[str, Any]]:
    """Every field with passes or recordings: id, name, passes, cells, area, first and last pass, bounds;
    its boundary's area and farm (``area_ha``: the boundary's, None without one; ``worked_area_ha``: the
    passes'), and with ``rule`` its seasons."""
    p = passes_t.c
    agg = select(
        p.field_id,
        func.count(p.id).label("passes"),
        func.coalesce(func.sum(p.area_ha), 0.0).label("area_ha"),
        func.min(p.t_start_ns).label("first_ns"),
        func.max(p.t_end_ns).label("last_ns"),
        *[func.min(p[f"{e}_{a}_deg"]).label(f"{e}_{a}_min") for e in ("start", "end") for a in ("lat", "lon")],
        *[func.max(p[f"{e}_{a}_deg"]).label(f"{e}_{a}_max") for e in ("start", "end") for a in ("lat", "lon")],
    ).group_by(p.field_id)
    with engine.connect() as conn:
        stats = {r["field_id"]: dict(r) for r in conn.execute(agg).mappings()}
        fcols = (fields_t.c.id, fields_t.c.name, fields_t.c.farm, fields_t.c.boundary_area_ha,
                 fields_t.c.boundary_wkt != "")  # fmt: skip
        frows = {int(r[0]): r for r in conn.execute(select(*fcols))}
        names = {k: str(r[1]) for k, r in frows.items()}
        recs = {
            k: int(v)
            for k, v in conn.execute(
                select(recordings_t.c.field_id, func.count(recordings_t.c.id)).group_by(recordings_t.c.field_id)
            )
        }
    out = []
    any_boundary = any(bool(r[4]) for r in frows.values())
    keys = sorted(set(names) | {k for k in stats if k is not None}) + ([None] if None in stats else [])
    for fid in keys:
        s = stats.get(fid, {})
        bounds = None
        if s:
            lim = {}
            for a in ("lat", "lon"):
                lo = [v for v in (s.get(f"start_{a}_min"), s.get(f"end_{a}_min")) if v is not None and math.isfinite(v)]
                hi = [v for v in (s.get(f"start_{a}_max"), s.get(f"end_{a}_max")) if v is not None and math.isfinite(v)]
                if lo and hi:
                    lim[a] = (min(lo), max(hi))
            if len(lim) == 2:
                bounds = [[lim["lat"][0], lim["lon"][0]], [lim["lat"][1], lim["lon"][1]]]
        out.append(
            {
                "id": NO_FIELD if fid is None else int(fid),
                "name": "" if fid is None else names.get(fid, ""),
                "label": ("(outside every boundary)" if any_boundary else "(no field)") if fid is None
                else names.get(fid, ""),
                "passes": int(s.get("passes", 0)),
                "recordings": int(recs.get(fid, 0)),
                "farm": "" if fid is None else str(frows[fid][2] or ""),
                "boundary": False if fid is None else bool(frows[fid][4]),
                "area_ha": None if fid is None or frows[fid][3] is None else plain(float(frows[fid][3])),
                "worked_area_ha": plain(float(s.get("area_ha") or 0.0)),
                "first_utc": iso(s.get("first_ns")),
                "last_utc": iso(s.get("last_ns")),
                "bounds": bounds,
            }
        )
    if rule is not None:
        seasons = field_seasons(engine, rule)
        for f in out:
            f["seasons"] = seasons.get(f["id"], [])
    return out


def field_exists(engine: Engine, field_id: int) -> bool:
    with engine.connect() as conn:
        if field_id == NO_FIELD:
            return conn.execute(select(passes_t.c.id).where(passes_t.c.field_id.is_(None)).limit(1)).first() is not None
        return conn.execute(select(fields_t.c.id).where(fields_t.c.id == field_id)).first() is not None


def list_sessions(
    engine: Engine, field_id: int | None = None, since_ns: int | None = None, until_ns: int | None = None
) -> list[dict[str, Any]]:
    """Recording sessions (a session's files together), newest first, with their passes counted."""
    r = recordings_t.c
    q = select(r.id, r.name, r.session_id, r.file_index, r.tractor, r.implement, r.operator, r.field_id, r.source,
               r.start_ns, r.end_ns, fields_t.c.name.label("field")).select_from(
        recordings_t.outerjoin(fields_t, r.field_id == fields_t.c.id)
    )  # fmt: skip
    if field_id is not None:
        q = q.where(r.field_id.is_(None) if field_id == NO_FIELD else r.field_id == field_id)
    counts = select(passes_t.c.session_id, func.count(passes_t.c.id), func.coalesce(func.sum(passes_t.c.area_ha), 0.0))
    counts = counts.group_by(passes_t.c.session_id)
    with engine.connect() as conn:
        files = [dict(x) for x in conn.execute(q.order_by(r.session_id, r.file_index)).mappings()]
        n = {s: (int(c), float(a)) for s, c, a in conn.execute(counts)}
    sessions: dict[str, dict[str, Any]] = {}
    for f in files:
        s = sessions.setdefault(
            f["session_id"],
            {
                "session_id": f["session_id"],
                "field_id": f["field_id"] or NO_FIELD,
                "field": f["field"] or "",
                "tractor": f["tractor"],
                "implement": f["implement"],
                "operator": f["operator"],
                "source": f["source"],
                "start_ns": f["start_ns"],
                "end_ns": f["end_ns"],
                "files": [],
            },
        )
        s["files"].append({"id": f["id"], "name": f["name"], "index": f["file_index"],
                           "start_utc": iso(f["start_ns"]), "end_utc": iso(f["end_ns"])})  # fmt: skip
        for k, pick in (("start_ns", min), ("end_ns", max)):
            if f[k] is not None:
                s[k] = f[k] if s[k] is None else pick(s[k], f[k])
    out = []
    for s in sessions.values():
        if since_ns is not None and (s["end_ns"] is None or s["end_ns"] < since_ns):
            continue
        if until_ns is not None and (s["start_ns"] is None or s["start_ns"] >= until_ns):
            continue
        s["passes"], s["area_ha"] = n.get(s["session_id"], (0, 0.0))
        s["start_utc"], s["end_utc"] = iso(s.pop("start_ns")), iso(s.pop("end_ns"))
        out.append(s)
    out.sort(key=lambda s: s["start_utc"] or "", reverse=True)
    return out


def session_files(engine: Engine, session_id: str, first_id: int, last_id: int) -> list[dict[str, Any]]:
    """The files of a session from one recording to another (by file index), in order."""
    r = recordings_t.c
    with engine.connect() as conn:
        q = select(r.id, r.path, r.name, r.file_index, r.tractor).where(r.session_id == session_id)
        rows = [dict(x) for x in conn.execute(q.order_by(r.file_index)).mappings()]
    idx = {x["id"]: x["file_index"] for x in rows}
    lo, hi = idx.get(first_id), idx.get(last_id, idx.get(first_id))
    if lo is None or hi is None:
        return []
    return [x for x in rows if lo <= x["file_index"] <= hi]


def tractors(engine: Engine) -> list[dict[str, Any]]:
    """Every tractor with passes: its passes counted and its newest pass (the one that ended last)."""
    p = passes_t.c
    newest = select(p.tractor, func.max(p.t_end_ns).label("t_end"), func.count(p.id).label("n")).group_by(p.tractor)
    with engine.connect() as conn:
        agg = {str(t): (e, int(n)) for t, e, n in conn.execute(newest)}
        out = []
        for t, (end, n) in sorted(agg.items()):
            q = (select(p.id, p.number, p.t_start_ns, p.t_end_ns, fields_t.c.name.label("field"))
                 .select_from(passes_t.outerjoin(fields_t, p.field_id == fields_t.c.id))
                 .where((p.tractor == t) & (p.t_end_ns == end)).order_by(p.id.desc()).limit(1))  # fmt: skip
            r = conn.execute(q).mappings().first()
            newest_pass = None if r is None else {
                "id": int(r["id"]), "number": int(r["number"]), "field": r["field"] or "",
                "start_utc": iso(r["t_start_ns"]), "end_utc": iso(r["t_end_ns"]),
            }  # fmt: skip
            out.append({"tractor": t, "passes": n, "newest_pass": newest_pass})
    return out


def recordings(engine: Engine) -> list[tuple[int, str, str]]:
    """(id, path, name) of every recording."""
    r = recordings_t.c
    with engine.connect() as conn:
        return [(int(a), str(b), str(c)) for a, b, c in conn.execute(select(r.id, r.path, r.name))]


#: cell columns a layer's GeoJSON carries besides the layer's value: where the cell is and how much to trust it
PLACE_COLUMNS = ("pass_id", "cell_index", "lat0_deg", "lon0_deg", "lat1_deg", "lon1_deg")
#: per-cell confidence columns the page shows in its tooltip (those the database has)
CONFIDENCE_CANDIDATES = ("confidence", "samples", "kept_samples", "resistance_sd_kn", "depth_source",
                         "depth_wheel_share", "fix_quality", "rtk_share", "faults_seen")  # fmt: skip
CONFIDENCE_COLUMNS = tuple(c for c in CONFIDENCE_CANDIDATES if c in cells_t.c)


_INT_CELL = frozenset(k for k, c in cells_t.c.items() if isinstance(c.type, (Integer, BigInteger)))
_NUMERIC_CELL = _INT_CELL | frozenset(k for k, c in cells_t.c.items() if isinstance(c.type, Float))


def cells(
    engine: Engine,
    value_columns: Sequence[str],
    field_id: int | None = None,
    pass_ids: Sequence[int] = (),
    since_ns: int | None = None,
    until_ns: int | None = None,
    extra: Sequence[str] = CONFIDENCE_COLUMNS,
) -> dict[str, np.ndarray]:
    """Cells of a field's passes (or of given passes) as numpy columns, in pass
    and cell order, with each cell's implement width (``width_m``, from its
    pass's area over distance). NULL floats are NaN."""
    names = list(dict.fromkeys([*PLACE_COLUMNS, *value_columns, *extra]))
    p = passes_t.c
    width = (p.area_ha * 10_000.0 / func.nullif(p.distance_m, 0.0)).label("width_m")
    q = select(*[cells_t.c[n] for n in names], width).select_from(cells_t.join(passes_t, cells_t.c.pass_id == p.id))
    fc = _field_clause(field_id)
    if fc is not None:
        q = q.where(fc)
    if pass_ids:
        q = q.where(p.id.in_(list(pass_ids)))
    if since_ns is not None:
        q = q.where(p.t_start_ns >= since_ns)
    if until_ns is not None:
        q = q.where(p.t_start_ns < until_ns)
    q = q.order_by(cells_t.c.pass_id, cells_t.c.cell_index)
    with engine.connect() as conn:
        res = conn.execute(q)
        # the driver's plain tuples: numpy converts them in C (SQLAlchemy's rows it would ask key by key)
        raw = getattr(res, "cursor", None)
        rows = raw.fetchall() if raw is not None else [tuple(r) for r in res]
        res.close()
    all_names = [*names, "width_m"]
    numeric = all(n == "width_m" or n in _NUMERIC_CELL for n in names)
    out: dict[str, np.ndarray] = {}
    if numeric:
        # every column a number: one conversion of the whole result (None becomes NaN), then columns
        a = np.array(rows, dtype=np.float64).reshape(len(rows), len(all_names))
        for i, n in enumerate(all_names):
            out[n] = a[:, i].astype(np.int64) if n in _INT_CELL else a[:, i].copy()
    else:
        cols = list(zip(*rows, strict=True)) if rows else [() for _ in all_names]
        for n, c in zip(all_names, cols, strict=True):
            if n in _INT_CELL:
                out[n] = np.array(c, dtype=np.int64)
            elif n == "width_m" or n in _NUMERIC_CELL:
                out[n] = np.array(c, dtype=np.float64)  # None becomes NaN
            else:
                out[n] = np.array(c, dtype=object)
    w = out["width_m"]
    out["width_m"] = np.where(np.isfinite(w) & (w > 0), w, 3.0)
    return out


def column_coverage(engine: Engine, field_id: int, columns: Sequence[str]) -> dict[str, int]:
    """How many of a field's cells have a value in each column."""
    p = passes_t.c
    q = select(*[func.count(cells_t.c[c]) for c in columns]).select_from(
        cells_t.join(passes_t, cells_t.c.pass_id == p.id)
    )
    fc = _field_clause(field_id)
    if fc is not None:
        q = q.where(fc)
    with engine.connect() as conn:
        row = conn.execute(q).first()
    return {c: int(v or 0) for c, v in zip(columns, row or [0] * len(columns), strict=True)}


def pass_tracks(engine: Engine, field_id: int | None, pass_ids: Sequence[int] = ()) -> dict[int, np.ndarray]:
    """Each pass's track (lat, lon): the one the database holds (``track_wkt``, the GNSS path simplified to
    0.1 m); for a pass without one (written by an older tlog, not reindexed since) its cells' start points
    and the last cell's end, at the tine."""
    p = passes_t.c
    q = select(p.id, p.track_wkt).where(p.track_wkt != "")
    fc = _field_clause(field_id)
    if fc is not None:
        q = q.where(fc)
    if pass_ids:
        q = q.where(p.id.in_(list(pass_ids)))
    out: dict[int, np.ndarray] = {}
    with engine.connect() as conn:
        for pid_, wkt in conn.execute(q):
            line = from_wkt(wkt)
            if line.shape[0] >= 2:
                out[int(pid_)] = line
    c = cells(engine, (), field_id=field_id, pass_ids=pass_ids, extra=())
    pid = c["pass_id"]
    if not pid.size:
        return out
    cuts = np.flatnonzero(np.diff(pid)) + 1
    for seg in np.split(np.arange(pid.size), cuts):
        lat = np.append(c["lat0_deg"][seg], c["lat1_deg"][seg[-1]])
        lon = np.append(c["lon0_deg"][seg], c["lon1_deg"][seg[-1]])
        ok = np.isfinite(lat) & np.isfinite(lon)
        if ok.sum() >= 2 and int(pid[seg[0]]) not in out:
            out[int(pid[seg[0]])] = np.stack([lat[ok], lon[ok]], axis=1)
    return out


__all__ = ["CELL_COLUMNS", "LIST_COLUMNS", "NO_FIELD", "SORT_COLUMNS", "PassQuery"]
