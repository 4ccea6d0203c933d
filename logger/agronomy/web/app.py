"""The ASGI application behind ``tlog serve``: a JSON API under ``/api/v1/``
(described by its OpenAPI document at ``/api/v1/openapi.json``) over the
summary database, read-only, and the page (static files shipped in the
package; nothing is fetched from anywhere else).

Every path and query value is validated; a bad one gets a 4xx with a message
saying which value and why (never a stack trace). With a token every request
needs it, as ``Authorization: Bearer <token>`` or the ``tlog_token`` cookie the
page's sign-in sets; without it the answer is 401. At the office each user has a
token of their own (``tlog serve users``; a revoked one gets 401), and every
request is logged, one line: user, method, path, status.
"""

from __future__ import annotations

import hmac
import json
import logging
import math
import tempfile
from collections.abc import MutableMapping
from dataclasses import dataclass, field
from datetime import UTC, date, datetime
from enum import Enum
from importlib import resources
from pathlib import Path
from typing import Annotated, Any, Literal
from urllib.parse import parse_qs

import numpy as np
from fastapi import FastAPI, Query, Request
from fastapi import Path as PathParam
from fastapi.exceptions import RequestValidationError
from fastapi.responses import HTMLResponse, JSONResponse, RedirectResponse, Response
from pydantic import Field
from sqlalchemy import Engine
from sqlalchemy.exc import OperationalError, SQLAlchemyError
from starlette.exceptions import HTTPException
from starlette.middleware.gzip import GZipMiddleware
from starlette.staticfiles import StaticFiles

from processing import __version__
from processing import fields as pf
from processing.control import band_mm
from storage import fleet_db

from . import geojson, queries
from . import seasons as season_maps
from .db import describe, readonly_engine
from .exports import Selection, registry, render, select_passes
from .fieldmaps import FieldMapsCache, Unavailable, maps_installed, render_field_export, squares
from .layers import CELL_LAYERS, LAYERS, SURFACE_LAYERS, Layer
from .models import (
    Comparison,
    ExportInfo,
    FeatureCollection,
    FieldDetail,
    FieldInfo,
    Info,
    Invalid,
    PassDetail,
    PassList,
    Problem,
    Session,
    SessionDetail,
    TractorInfo,
)
from .series import HitchIndex, OfficeCopies, PassSpan, Recordings, SeriesCache, sources
from .users import UserTokens

log = logging.getLogger("tlog.serve")

API = "/api/v1"
COOKIE = "tlog_token"
MAX_ID = 2**31 - 1
_NS_MIN, _NS_MAX = -(2**63) + 1, 2**63 - 1
GEOJSON = "application/geo+json"


@dataclass
class ServeOptions:
    """What ``tlog serve`` serves and how."""

    db: str
    recordings: Path | None = None
    #: every request must carry it (this, or a user's token: required when listening beyond loopback)
    token: str | None = None
    #: the users file (``tlog serve users``): each user's token, hashed
    users: Path | None = None
    host: str = "127.0.0.1"
    port: int = 8765
    #: when a season (work campaign) starts: a calendar year by default
    season: pf.SeasonRule = field(default_factory=pf.SeasonRule)
    extra: dict[str, Any] = field(default_factory=dict)


class JSONBody(JSONResponse):
    """JSON without NaN (the handlers hand over plain values; NaN becomes null)."""

    def render(self, content: Any) -> bytes:
        return json.dumps(content, separators=(",", ":"), allow_nan=False, default=_default).encode()


class GeoJSONBody(JSONBody):
    """GeoJSON (the handlers hand over text already built)."""

    media_type = GEOJSON


def _default(o: Any) -> Any:
    if isinstance(o, np.generic):
        return queries.plain(o.item())
    raise TypeError(f"{type(o).__name__} is not JSON")


def _clean(obj: Any) -> Any:
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _clean(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_clean(v) for v in obj]
    return queries.plain(obj)


def _ns(t: datetime | date | None) -> int | None:
    """UTC ns of a query's date or date-time (a date: its midnight UTC; no zone: UTC), clamped to int64."""
    if t is None:
        return None
    if not isinstance(t, datetime):
        t = datetime(t.year, t.month, t.day)
    if t.tzinfo is None:
        t = t.replace(tzinfo=UTC)
    try:
        s = (t - datetime(1970, 1, 1, tzinfo=UTC)).total_seconds()
    except OverflowError:
        return _NS_MIN
    return max(_NS_MIN, min(_NS_MAX, int(s * 1e9)))


def _problem(status: int, detail: str, headers: dict[str, str] | None = None) -> JSONBody:
    return JSONBody({"detail": detail}, status_code=status, headers=headers)


def _errors_text(errors: list[dict[str, Any]]) -> str:
    parts = []
    for e in errors:
        loc = [str(x) for x in e.get("loc", ())]
        where = f"{loc[0]} parameter {'.'.join(loc[1:])!r}" if len(loc) > 1 else ".".join(loc)
        parts.append(f"{where}: {e.get('msg', 'invalid')}")
    return "; ".join(parts) or "invalid request"


# --- the page's sign-in (token mode) --------------------------------------------------

_SIGN_IN = """<!DOCTYPE html><html lang="en"><head><meta charset="utf-8"><title>tlog: sign in</title>
<meta name="viewport" content="width=device-width, initial-scale=1">
<style>body{{font-family:system-ui,sans-serif;max-width:26em;margin:4em auto;padding:0 1em}}
input,button{{font-size:1.1em;padding:.5em;width:100%;box-sizing:border-box;margin:.3em 0}}</style></head>
<body><h1>tlog</h1><p>{message}</p><form method="post" action="/login">
<label for="token">Token</label>
<input id="token" name="token" type="password" autocomplete="current-password" autofocus>
<button type="submit">Sign in</button></form></body></html>"""


#: the user name the access log gives a request made with the server's one --token
SHARED_TOKEN_USER = "(token)"
access_log = logging.getLogger("tlog.serve.access")


class TokenGuard:
    """ASGI middleware: every request carries a token (bearer header or cookie): the server's one
    (``--token``) or a user's (``--users``), else 401; each request logged, one line: user, method, path,
    status (``tlog.serve.access``)."""

    def __init__(self, app: Any, token: str | None, users: UserTokens | None = None) -> None:
        self.app = app
        self.token = token.encode() if token else None
        self.users = users

    def _user(self, given: bytes) -> str | None:
        if self.token is not None and hmac.compare_digest(given, self.token):
            return SHARED_TOKEN_USER
        return self.users.user(given) if self.users is not None and given else None

    def _who(self, headers: list[tuple[bytes, bytes]]) -> str | None:
        for k, v in headers:
            if k == b"authorization" and v[:7].lower() == b"bearer ":
                who = self._user(v[7:].strip())
                if who is not None:
                    return who
            if k == b"cookie":
                for part in v.split(b";"):
                    name, _, val = part.strip().partition(b"=")
                    if name == COOKIE.encode():
                        who = self._user(val)
                        if who is not None:
                            return who
        return None

    async def __call__(self, scope: MutableMapping[str, Any], receive: Any, send: Any) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        path = scope.get("path", "")
        status = [0]
        who: str | None = None

        async def sent(msg: MutableMapping[str, Any]) -> None:
            if msg.get("type") == "http.response.start":
                status[0] = int(msg.get("status", 0))
            await send(msg)

        try:
            if path == "/login" and scope.get("method") == "POST":
                who = await self._login(scope, receive, sent)
                return
            who = self._who(scope.get("headers", []))
            if who is not None:
                await self.app(scope, receive, sent)
                return
            if path.startswith(API) or path.startswith("/static"):
                resp: Response = _problem(
                    401,
                    "this server needs a token: send 'Authorization: Bearer <token>' (or sign in on the page)",
                    {"WWW-Authenticate": 'Bearer realm="tlog"'},
                )
            else:
                resp = HTMLResponse(_SIGN_IN.format(message="This tlog server needs a token."), status_code=401,
                                    headers={"WWW-Authenticate": 'Bearer realm="tlog"'})  # fmt: skip
            await resp(scope, receive, sent)
        finally:
            access_log.info("%s %s %s %d", who or "-", scope.get("method", ""), path, status[0])

    async def _login(self, scope: MutableMapping[str, Any], receive: Any, send: Any) -> str | None:
        body = b""
        while True:
            msg = await receive()
            body += msg.get("body", b"")
            if len(body) > 10_000:
                break
            if not msg.get("more_body"):
                break
        given = (parse_qs(body.decode("utf-8", "replace")).get("token") or [""])[0].strip().encode()
        who = self._user(given) if given else None
        if who is not None:
            resp: Response = RedirectResponse("/", status_code=303)
            resp.set_cookie(COOKIE, given.decode(), httponly=True, samesite="strict", path="/")
        else:
            resp = HTMLResponse(_SIGN_IN.format(message="That is not this server's token."), status_code=401)
        await resp(scope, receive, send)
        return who


# --- the application ----------------------------------------------------------------------


class State:
    """What the handlers share: the engine, the recordings, caches."""

    def __init__(self, options: ServeOptions, engine: Engine) -> None:
        self.options = options
        self.engine = engine
        #: an office database: every tractor's passes, its recordings in the office's copies
        self.office = fleet_db.is_office(engine)
        copies = OfficeCopies(engine, options.recordings) if self.office else None
        self.recordings = Recordings(options.recordings, office=copies)
        self.hitch = HitchIndex(self.recordings)
        self.series = SeriesCache()
        self.maps = FieldMapsCache(self.recordings)
        self.exports = registry(maps_installed())


def _layer_infos(st: State, field_id: int | None) -> list[dict[str, Any]]:
    cols = [layer.column for layer in CELL_LAYERS.values() if layer.column]
    cov = queries.column_coverage(st.engine, field_id, cols) if field_id is not None else {}
    # a field's surfaces: whether its recordings are all at hand (they are made on first use, not here)
    maps_why = maps_installed()
    if field_id is not None and not maps_why:
        try:
            st.maps.locate(st.engine, field_id)
        except Unavailable as exc:
            maps_why = str(exc)
    out = []
    for layer in LAYERS.values():
        n = cov.get(layer.column or "", 0) if field_id is not None else 0
        if not layer.from_cells:
            available, reason = False, layer.needs or "no cell column for it in this database"
        elif field_id is not None and n == 0:
            available, reason = False, "no cell of this field has a value for it"
        else:
            available, reason = True, ""
        s_ok = layer.surface and not maps_why
        s_why = "" if s_ok else maps_why if layer.surface else "no surface is made of it"
        out.append({"name": layer.name, "label": layer.label, "unit": layer.unit, "diverging": layer.diverging,
                    "percent": layer.percent, "available": available, "reason": reason, "cells": n,
                    "surface": layer.surface, "surface_available": s_ok, "surface_reason": s_why})  # fmt: skip
    return out


def _export_infos(st: State) -> list[dict[str, Any]]:
    return [{"kind": e.kind, "label": e.label, "media_type": e.media_type, "available": e.available,
             "note": e.missing or e.note, "scope": e.scope} for e in st.exports.values()]  # fmt: skip


LayerName = Enum("LayerName", {k.replace("-", "_"): k for k in LAYERS}, type=str)  # type: ignore[misc]
CellLayerName = Enum("CellLayerName", {k.replace("-", "_"): k for k in CELL_LAYERS}, type=str)  # type: ignore[misc]
SurfaceName = Enum("SurfaceName", {k.replace("-", "_"): k for k in SURFACE_LAYERS}, type=str)  # type: ignore[misc]
SortKey = Enum("SortKey", {k: k for k in ("field", *queries.SORT_COLUMNS)}, type=str)  # type: ignore[misc]
WorkMode = Literal["work-rate", "fuel", "depth"]
Hitch = Literal["tlog", "position", "draught", "mixed", "unknown"]

_ERR: dict[int | str, dict[str, Any]] = {
    400: {"model": Problem, "description": "a value that cannot be served"},
    401: {"model": Problem, "description": "the server's token is missing or wrong"},
    404: {"model": Problem, "description": "no such thing in the database"},
    422: {"model": Invalid, "description": "a path or query value that does not validate"},
    503: {"model": Problem, "description": "the database cannot be read just now"},
}


#: the errors as JSON whatever the route's own media type (the models are registered by the JSON routes)
_ERR_JSON: dict[int | str, dict[str, Any]] = {
    k: {"description": v["description"],
        "content": {"application/json": {"schema": {"$ref": f"#/components/schemas/{v['model'].__name__}"}}}}
    for k, v in _ERR.items()
}  # fmt: skip


def _geo_responses() -> dict[int | str, dict[str, Any]]:
    return {200: {"model": FeatureCollection, "description": "GeoJSON (WGS84)"}, **_ERR_JSON}


_Since = Annotated[datetime | None, Query(description="passes starting at or after (UTC date or date-time)")]
_Until = Annotated[datetime | None, Query(description="passes starting before (UTC date or date-time)")]
_FieldId = Annotated[int, PathParam(ge=0, le=MAX_ID, description="the field's id (0: passes without a field)")]
_PassId = Annotated[int, PathParam(ge=1, le=MAX_ID, description="the pass's id")]
PassIdItem = Annotated[int, Field(ge=1, le=MAX_ID)]


def create_app(options: ServeOptions, engine: Engine | None = None) -> Any:
    """The ASGI app (wrapped in the token guard when a token is set)."""
    st = State(options, engine if engine is not None else readonly_engine(options.db))
    guarded = bool(options.token) or options.users is not None
    app = FastAPI(
        title="tlog",
        version=__version__,
        summary="Passes, maps and exports of tlog's summary database (read-only)",
        openapi_url=f"{API}/openapi.json",
        docs_url=None,  # Swagger UI and ReDoc load from a CDN: not on an offline appliance
        redoc_url=None,
        default_response_class=JSONBody,
        responses={401: _ERR[401]} if guarded else None,
    )
    app.state.tlog = st
    static_dir = Path(str(resources.files("logger.agronomy.web") / "static"))

    @app.exception_handler(RequestValidationError)
    async def invalid(_req: Request, exc: RequestValidationError) -> Response:
        errs = [{k: v for k, v in e.items() if k in ("loc", "msg", "type")} for e in exc.errors()]
        errs = [{**e, "loc": [str(x) for x in e.get("loc", ())]} for e in errs]
        return JSONBody({"error": _errors_text(errs), "detail": errs}, status_code=422)

    @app.exception_handler(HTTPException)
    async def http_error(_req: Request, exc: HTTPException) -> Response:
        detail = exc.detail if isinstance(exc.detail, str) else json.dumps(exc.detail)
        if exc.status_code == 404 and detail == "Not Found":
            detail = f"no such page or API path (the API is under {API}/, described by {API}/openapi.json)"
        if exc.status_code == 405:
            detail = "this path only answers GET"
        return _problem(exc.status_code, detail, getattr(exc, "headers", None))

    @app.exception_handler(OperationalError)
    async def db_busy(_req: Request, exc: OperationalError) -> Response:
        log.warning("database: %s", exc)
        return _problem(503, f"the summary database cannot be read just now ({exc.orig}); try again")

    @app.exception_handler(SQLAlchemyError)
    async def db_error(_req: Request, exc: SQLAlchemyError) -> Response:
        log.exception("database error")
        return _problem(500, f"the summary database answered with an error ({type(exc).__name__}); see the log")

    @app.exception_handler(Exception)
    async def crash(_req: Request, exc: Exception) -> Response:
        log.exception("unhandled error")
        return _problem(500, f"internal error ({type(exc).__name__}); the server's log has the details")

    def not_found(what: str) -> HTTPException:
        return HTTPException(404, what)

    def hitch_of(rows: list[dict[str, Any]]) -> None:
        recs = {rid: (p, n) for rid, p, n in queries.recordings(st.engine)} if rows else {}
        for r in rows:
            rid = r.pop("recording_id", None)
            path, name = recs.get(rid, ("", ""))
            r["hitch"] = st.hitch.hitch(rid, path, name) if rid is not None else HitchIndex.UNKNOWN

    # --- API ---------------------------------------------------------------------

    @app.get(f"{API}/info", responses={200: {"model": Info}, **_ERR}, tags=["meta"])
    def info() -> Response:
        """The server: its tlog, its database, where it looks for recordings, its layers and exports."""
        return JSONBody({
            "tlog_version": __version__,
            "database": describe(options.db),
            "dialect": st.engine.dialect.name,
            "recordings": str(options.recordings) if options.recordings else None,
            "token_required": bool(options.token) or options.users is not None,
            "office": st.office,
            "layers": _layer_infos(st, None),
            "exports": _export_infos(st),
        })  # fmt: skip

    @app.get(f"{API}/fields", responses={200: {"model": list[FieldInfo]}, **_ERR}, tags=["fields"])
    def fields() -> Response:
        """Every field with its passes counted, its boundary's area (``area_ha``; None without one), the area
        its passes worked (``worked_area_ha``), first and last pass, bounds and seasons. Passes are in the
        field whose boundary holds most of their track (id 0: outside every boundary, or no field typed)."""
        return JSONBody(_clean(queries.list_fields(st.engine, options.season)))

    def field_known(field_id: int) -> None:
        if not queries.field_exists(st.engine, field_id):
            raise not_found(f"no field {field_id} (GET {API}/fields lists them)")

    def field_row(field_id: int) -> dict[str, Any]:
        for f in queries.list_fields(st.engine, options.season):
            if f["id"] == field_id:
                return f
        raise not_found(f"no field {field_id} (GET {API}/fields lists them)")

    @app.get(f"{API}/fields/{{field_id}}", responses={200: {"model": FieldDetail}, **_ERR}, tags=["fields"])
    def field_detail(field_id: _FieldId) -> Response:
        """A field, its layers (available or not, and why) and the exports."""
        f = field_row(field_id)
        seasons = [int(x["season"]) for x in f.get("seasons") or []]
        return JSONBody(_clean({"field": f, "layers": _layer_infos(st, field_id), "exports": _export_infos(st),
                                "seasons": seasons, "season_rule": options.season.describe()}))  # fmt: skip

    @app.get(f"{API}/fields/{{field_id}}/boundary", responses=_geo_responses(), tags=["fields"],
             response_class=GeoJSONBody)  # fmt: skip
    def field_boundary(field_id: _FieldId) -> Response:
        """The field's boundary (``tlog field import``) as one MultiPolygon feature with its area, farm and
        source; no feature for a field without one."""
        f = field_row(field_id)
        wkt = queries.boundary_of(st.engine, field_id)
        feats = []
        if wkt:
            import shapely

            geo = json.loads(shapely.to_geojson(shapely.from_wkt(wkt)))
            feats.append({"type": "Feature", "geometry": geo,
                          "properties": {"id": field_id, "name": f["name"], "farm": f["farm"],
                                         "area_ha": f["area_ha"]}})  # fmt: skip
        body = json.dumps({"type": "FeatureCollection", "count": len(feats), "features": feats}, allow_nan=False)
        return Response(body, media_type=GEOJSON)

    @app.get(f"{API}/fields/{{field_id}}/seasons/difference", responses=_geo_responses(), tags=["compare"],
             response_class=GeoJSONBody)  # fmt: skip
    def season_difference(
        field_id: _FieldId,
        a: Annotated[int, Query(ge=1970, le=2200, description="season A (the year it starts)")],
        b: Annotated[int, Query(ge=1970, le=2200, description="season B")],
        layer: Annotated[CellLayerName, Query()] = CellLayerName.soil_resistance,  # type: ignore[attr-defined]
        grid_m: Annotated[float, Query(ge=2, le=50, description="grid square, m")] = 5.0,
        z: Annotated[float, Query(ge=0, le=10, description="a change: |B - A| > z x combined error")] = 1.0,
    ) -> Response:
        """Season B − A of one layer of the field on a common grid clipped to its boundary: each season's
        cells kriged (its standard error beside it; IDW where no variogram holds, said so), and per square
        both values, both errors, the combined error sqrt(se_A² + se_B²) and whether |B − A| is larger than
        ``z`` times it (``significant``: the squares the page colours)."""
        f = field_row(field_id)
        lay = LAYERS[layer.value]
        assert lay.column is not None
        try:
            cols, about = season_maps.difference(st.engine, field_id, lay.column, lay.unit, options.season, a, b,
                                                 grid_m, z)  # fmt: skip
        except ValueError as exc:
            raise not_found(f"no season difference for field {f['label']}: {exc}") from None
        members = {"layer": lay.name, "label": lay.label, "unit": lay.unit, "a": f"season {a}",
                   "b": f"season {b}", **_clean(about)}  # fmt: skip
        return Response(season_maps.collection(cols, members), media_type=GEOJSON)

    @app.get(
        f"{API}/fields/{{field_id}}/layers/{{layer}}",
        responses=_geo_responses(),
        tags=["maps"],
        response_class=GeoJSONBody,
    )
    def field_layer(
        field_id: _FieldId,
        layer: LayerName,
        since: _Since = None,
        until: _Until = None,
        pass_id: Annotated[list[PassIdItem] | None, Query(description="only these passes of the field")] = None,
    ) -> Response:
        """One layer of a field's cells as GeoJSON polygons (the rectangles the implement worked), with each
        cell's value, pass, and confidence (samples and whatever else the database holds per cell)."""
        field_known(field_id)
        return layer_response(LAYERS[layer.value], field_id, tuple(pass_id or ()), _ns(since), _ns(until))

    def layer_response(lay: Layer, field_id: int | None, ids: tuple[int, ...], since: int | None,
                       until: int | None) -> Response:  # fmt: skip
        if not lay.from_cells or lay.column is None:
            raise not_found(f"layer {lay.name} is not available: {lay.needs}")
        if any(not 1 <= i <= MAX_ID for i in ids):
            raise HTTPException(400, f"pass ids are between 1 and {MAX_ID}")
        c = queries.cells(st.engine, [lay.column], field_id=field_id, pass_ids=ids, since_ns=since, until_ns=until)
        clipped = _clip_cells(c, field_id)
        members = {"layer": lay.name, "label": lay.label, "unit": lay.unit, "diverging": lay.diverging,
                   "percent": lay.percent, "confidence": list(queries.CONFIDENCE_COLUMNS),
                   "outside_boundary": clipped}  # fmt: skip
        text = geojson.cells_collection(c, lay.column, queries.CONFIDENCE_COLUMNS, members, lay.diverging)
        return Response(text, media_type=GEOJSON)

    def _clip_cells(c: dict[str, Any], field_id: int | None) -> int:
        """Keep the cells whose midpoint lies inside the field's boundary (in place); how many were dropped."""
        wkt = queries.boundary_of(st.engine, field_id) if field_id is not None else ""
        if not wkt or not c["pass_id"].size:
            return 0
        keep = pf.inside(wkt, (c["lat0_deg"] + c["lat1_deg"]) / 2, (c["lon0_deg"] + c["lon1_deg"]) / 2)
        for k in list(c):
            c[k] = c[k][keep]
        return int((~keep).sum())

    @app.get(
        f"{API}/fields/{{field_id}}/outlines", responses=_geo_responses(), tags=["maps"], response_class=GeoJSONBody
    )
    def field_outlines(field_id: _FieldId, since: _Since = None, until: _Until = None) -> Response:
        """Each pass's track across the field (LineStrings), with the pass's id, number, start and work mode."""
        field_known(field_id)
        _total, rows = queries.list_passes(
            st.engine, queries.PassQuery(field_id=field_id, since_ns=_ns(since), until_ns=_ns(until), limit=10**6)
        )
        ids = [r["id"] for r in rows]
        tracks = queries.pass_tracks(st.engine, field_id) if ids else {}
        keep = set(ids)
        text = geojson.tracks_collection({k: v for k, v in tracks.items() if k in keep}, {r["id"]: r for r in rows})
        return Response(text, media_type=GEOJSON)

    @app.get(f"{API}/fields/{{field_id}}/surfaces/{{layer}}", responses=_geo_responses(), tags=["maps"],
             response_class=GeoJSONBody)  # fmt: skip
    def field_surface(field_id: _FieldId, layer: SurfaceName) -> Response:
        """A surface of the field (the interpolated grid: soil resistance, depth, elevation, micro-relief,
        roughness) or its management zones, as GeoJSON squares of the grid with each node's value and standard
        error (or zone), the method and the provenance. Made from the field's recordings on first use (seconds
        for a session) and kept while they are unchanged; 404 saying why when they cannot be."""
        f = field_row(field_id)
        try:
            made = st.maps.get(st.engine, field_id, f["name"])
            cols, about = squares(made, layer.value)
            wkt = queries.boundary_of(st.engine, field_id)
            if wkt:  # the squares whose centre lies inside the boundary
                keep = pf.inside(wkt, cols["lat"][:, :4].mean(axis=1), cols["lon"][:, :4].mean(axis=1))
                cols = {k: v[keep] for k, v in cols.items()}
                about["clipped_to_boundary"] = True
        except Unavailable as exc:
            raise not_found(f"the {layer.value} surface is not available: {exc}") from None
        lay = LAYERS[layer.value]
        members = {"layer": lay.name, "label": lay.label, "unit": about.get("unit", lay.unit),
                   "diverging": lay.diverging, "percent": False, "kind": "zones" if lay.name == "zones" else "surface",
                   "confidence": ["stderr"], **about}  # fmt: skip
        return Response(geojson.surface_collection(cols, members, lay.diverging), media_type=GEOJSON)

    @app.get(f"{API}/sessions", responses={200: {"model": list[Session]}, **_ERR}, tags=["sessions"])
    def sessions(
        field_id: Annotated[int | None, Query(ge=0, le=MAX_ID)] = None, since: _Since = None, until: _Until = None
    ) -> Response:
        """Recording sessions (a session's files together), newest first."""
        return JSONBody(_clean(queries.list_sessions(st.engine, field_id, _ns(since), _ns(until))))

    @app.get(f"{API}/sessions/{{session_id}}", responses={200: {"model": SessionDetail}, **_ERR}, tags=["sessions"])
    def session(session_id: Annotated[str, PathParam(min_length=1, max_length=1100)]) -> Response:
        """One session, its files and its passes."""
        found = [s for s in queries.list_sessions(st.engine) if s["session_id"] == session_id]
        if not found:
            raise not_found(f"no session {session_id!r} (GET {API}/sessions lists them)")
        _t, mine = queries.list_passes(st.engine, queries.PassQuery(session_id=session_id, limit=10**6))
        hitch_of(mine)
        return JSONBody(_clean({"session": found[0], "passes": mine}))

    @app.get(f"{API}/passes", responses={200: {"model": PassList}, **_ERR}, tags=["passes"])
    def passes(
        field_id: Annotated[int | None, Query(ge=0, le=MAX_ID, description="the field's id (0: no field)")] = None,
        field: Annotated[str | None, Query(max_length=200, description="the field's name")] = None,
        since: _Since = None,
        until: _Until = None,
        mode: Annotated[WorkMode | None, Query(description="work mode")] = None,
        hitch: Annotated[Hitch | None, Query(description="who drove the hitch (from the recording)")] = None,
        set_depth_min_mm: Annotated[float | None, Query(ge=0, le=2000)] = None,
        set_depth_max_mm: Annotated[float | None, Query(ge=0, le=2000)] = None,
        depth_min_mm: Annotated[float | None, Query(ge=-2000, le=2000, description="mean depth at least")] = None,
        depth_max_mm: Annotated[float | None, Query(ge=-2000, le=2000, description="mean depth at most")] = None,
        in_band_min: Annotated[float | None, Query(ge=0, le=1, description="share of distance in the band")] = None,
        tractor: Annotated[str | None, Query(max_length=100, description="the tractor's id")] = None,
        sort: Annotated[SortKey, Query(description="column to sort by")] = SortKey.t_start_ns,  # type: ignore[attr-defined]
        order: Annotated[Literal["asc", "desc"], Query()] = "asc",
        limit: Annotated[int, Query(ge=1, le=5000)] = 100,
        offset: Annotated[int, Query(ge=0, le=10**9)] = 0,
    ) -> Response:
        """Passes filtered (field, dates, work mode, hitch, depth band, tractor) and sorted, a page at a time."""
        rec_ids = None
        if hitch is not None:
            table = st.hitch.table(queries.recordings(st.engine))
            rec_ids = tuple(rid for rid, h in table.items() if h == hitch)
        q = queries.PassQuery(
            field_id=field_id, field=field, since_ns=_ns(since), until_ns=_ns(until), mode=mode,
            recording_ids=rec_ids, set_depth_min_mm=set_depth_min_mm, set_depth_max_mm=set_depth_max_mm,
            depth_min_mm=depth_min_mm, depth_max_mm=depth_max_mm, in_band_min=in_band_min, tractor=tractor,
            sort=sort.value,
            descending=order == "desc", limit=limit, offset=offset,
        )  # fmt: skip
        total, rows = queries.list_passes(st.engine, q)
        hitch_of(rows)
        return JSONBody({"total": total, "offset": offset, "limit": limit, "sort": sort.value, "order": order,
                         "passes": rows})  # fmt: skip

    def pass_row(pass_id: int) -> dict[str, Any]:
        r = queries.get_passes(st.engine, [pass_id]).get(pass_id)
        if r is None:
            raise not_found(f"no pass {pass_id} (GET {API}/passes lists them)")
        return r

    def span_of(r: dict[str, Any], files: list[dict[str, Any]]) -> PassSpan:
        return PassSpan(r["id"], r["tractor"], r["t_start_ns"], r["t_end_ns"],
                        tuple((f["path"], f["name"]) for f in files), r["session_id"])  # fmt: skip

    @app.get(f"{API}/tractors", responses={200: {"model": list[TractorInfo]}, **_ERR}, tags=["fleet"])
    def tractors() -> Response:
        """Every tractor with its passes counted and its newest pass; over an office database also what the
        office knows of it (``tlog fleet status``): its link, when it was last heard, what waits to be synced."""
        rows = {r["tractor"]: r for r in queries.tractors(st.engine)}
        known = {s.tractor: s for s in fleet_db.tractor_statuses(st.engine)} if st.office else {}
        out = []
        for t in sorted(set(rows) | set(known)):
            r = rows.get(t) or {"tractor": t, "passes": 0, "newest_pass": None}
            s = known.get(t)
            office = None if s is None else {
                "link": s.link, "link_downs": s.link_downs, "last_seen_utc": queries.iso(s.last_seen_ns),
                "pending_files": s.pending_files, "pending_bytes": s.pending_bytes,
                "pending_passes": s.pending_passes, "reported_utc": queries.iso(s.reported_ns),
                "last_sync_utc": queries.iso(s.last_sync_ns), "files": s.files, "live_messages": s.live_messages,
                "live_missing": s.live_missing,
            }  # fmt: skip
            out.append({**r, "office": office})
        return JSONBody(out)

    @app.get(f"{API}/passes/{{pass_id}}", responses={200: {"model": PassDetail}, **_ERR}, tags=["passes"])
    def pass_detail(
        pass_id: _PassId,
        points: Annotated[int, Query(ge=0, le=5000, description="chart points (0: no time series)")] = 600,
    ) -> Response:
        """A pass: its full summary, its files, and its time series down-sampled for the charts (read from
        the recording; when the file is absent the series says so and why)."""
        r = pass_row(pass_id)
        try:
            r["band_lo_mm"], r["band_hi_mm"] = band_mm(r["work_mode"], r["set_depth_mm"])
        except (ValueError, TypeError):
            r["band_lo_mm"] = r["band_hi_mm"] = None
        files = queries.session_files(st.engine, r["session_id"], r["recording_id"], r["end_recording_id"])
        r["hitch"] = st.hitch.hitch(r["recording_id"], files[0]["path"], files[0]["name"]) if files else "unknown"
        if points == 0:
            series: dict[str, Any] = {"available": False, "reason": "not asked for (points=0)"}
        else:
            series = st.series.get(span_of(r, files), st.recordings, points)
        copy, where = sources(span_of(r, files), st.recordings)
        found = copy == "live" or all(p is not None for _n, p in where)
        # found: at hand, or (at the office) its live copy is
        out_files = [{"id": f["id"], "name": f["name"], "index": f["file_index"],
                      "found": found or st.recordings.locate(f["path"], f["name"]) is not None}
                     for f in files]  # fmt: skip
        return JSONBody(_clean({"summary": r, "files": out_files, "series": series}))

    @app.get(f"{API}/passes/{{pass_id}}/cells", responses=_geo_responses(), tags=["maps"], response_class=GeoJSONBody)
    def pass_cells(pass_id: _PassId, layer: CellLayerName = CellLayerName.soil_resistance) -> Response:  # type: ignore[attr-defined]
        """One layer of one pass's cells as GeoJSON."""
        pass_row(pass_id)
        return layer_response(LAYERS[layer.value], None, (pass_id,), None, None)

    @app.get(f"{API}/compare", responses={200: {"model": Comparison}, **_ERR}, tags=["compare"])
    def compare(
        ids: Annotated[list[PassIdItem], Query(min_length=2, max_length=20, description="two or more pass ids")],
    ) -> Response:
        """Passes side by side: their summaries, and per figure each pass's value and its difference from the
        first pass's."""
        if any(not 1 <= i <= MAX_ID for i in ids):
            raise HTTPException(400, f"pass ids are between 1 and {MAX_ID}")
        rows = queries.get_passes(st.engine, ids)
        absent = [i for i in ids if i not in rows]
        if absent:
            raise not_found(f"no pass {', '.join(map(str, absent))}")
        ordered = [rows[i] for i in ids]
        table = []
        for key, label, unit in COMPARE_ROWS:
            vals = [queries.plain(r.get(key)) for r in ordered]
            base = vals[0]
            diff = [None if v is None or base is None else v - base for v in vals]
            table.append({"key": key, "label": label, "unit": unit, "values": vals, "diff": diff})
        return JSONBody(_clean({"passes": ordered, "rows": table}))

    @app.get(f"{API}/compare/difference", responses=_geo_responses(), tags=["compare"], response_class=GeoJSONBody)
    def difference(
        layer: Annotated[CellLayerName, Query()] = CellLayerName.soil_resistance,  # type: ignore[attr-defined]
        a: Annotated[list[PassIdItem] | None, Query(max_length=5000, description="set A: pass ids")] = None,
        b: Annotated[list[PassIdItem] | None, Query(max_length=5000, description="set B: pass ids")] = None,
        field_id: Annotated[int | None, Query(ge=0, le=MAX_ID, description="with a_year, b_year: a field")] = None,
        a_year: Annotated[
            int | None, Query(ge=1970, le=2200, description="set A: the field's passes that year")
        ] = None,
        b_year: Annotated[
            int | None, Query(ge=1970, le=2200, description="set B: the field's passes that year")
        ] = None,
        grid_m: Annotated[float, Query(ge=1, le=100, description="grid square, m")] = 5.0,
    ) -> Response:
        """A difference map, B − A, of two sets of passes (ids, or two seasons of a field) on a metric grid:
        each set's cells averaged per square; the squares both cover, with both means and the difference."""
        lay = LAYERS[layer.value]
        assert lay.column is not None
        if a and b:
            sets: list[dict[str, Any]] = [dict(pass_ids=tuple(a)), dict(pass_ids=tuple(b))]
            for ids in (a, b):
                if any(not 1 <= i <= MAX_ID for i in ids):
                    raise HTTPException(400, f"pass ids are between 1 and {MAX_ID}")
            label_a, label_b = (("pass " if len(x) == 1 else "passes ") + ", ".join(map(str, x)) for x in (a, b))
            found = queries.get_passes(st.engine, sorted({*a, *b}))
            absent = sorted({*a, *b} - set(found))
            if absent:
                raise not_found(f"no pass {', '.join(map(str, absent))}")
        elif field_id is not None and a_year is not None and b_year is not None:
            field_known(field_id)
            sets = [dict(zip(("since_ns", "until_ns"), options.season.bounds_ns(y), strict=True), field_id=field_id)
                    for y in (a_year, b_year)]  # fmt: skip
            label_a, label_b = f"season {a_year}", f"season {b_year}"
        else:
            raise HTTPException(400, "give two sets of passes (a=…&b=…) or a field and two seasons "
                                     "(field_id=…&a_year=…&b_year=…)")  # fmt: skip
        ca = queries.cells(st.engine, [lay.column], extra=(), **sets[0])
        cb = queries.cells(st.engine, [lay.column], extra=(), **sets[1])
        cols, stats = geojson.difference_grid(ca, cb, lay.column, grid_m)
        members = {"layer": lay.name, "label": lay.label, "unit": lay.unit, "percent": lay.percent, "a": label_a,
                   "b": label_b, "grid_m": grid_m, "stats": _clean(stats)}  # fmt: skip
        return Response(geojson.difference_collection(cols, members), media_type=GEOJSON)

    @app.get(f"{API}/exports", responses={200: {"model": list[ExportInfo]}, **_ERR}, tags=["exports"])
    def exports() -> Response:
        """Every export, available here or not (and why not)."""
        return JSONBody(_export_infos(st))

    _export_content = {e.media_type: {"schema": {"type": "string", "format": "binary"}} for e in st.exports.values()}

    @app.get(
        f"{API}/exports/{{kind}}",
        responses={200: {"content": _export_content, "description": "the file, as a download"}, **_ERR_JSON},
        tags=["exports"],
        response_class=Response,
    )
    def export(
        kind: Annotated[str, PathParam(max_length=40, description="an export's kind (GET /api/v1/exports lists them)")],
        field_id: Annotated[int | None, Query(ge=0, le=MAX_ID)] = None,
        pass_id: Annotated[list[PassIdItem] | None, Query(max_length=5000, description="these passes")] = None,
        since: _Since = None,
        until: _Until = None,
    ) -> Response:
        """An export of a field's passes (optionally within dates) or of the given passes, as a download."""
        e = st.exports.get(kind)
        if e is None:
            raise not_found(f"no export {kind!r} (exports: {', '.join(st.exports)})")
        if not e.available:
            raise not_found(f"the {e.label} export is not available: {e.missing}")
        if e.scope == "field":
            if field_id is None:
                raise HTTPException(400, f"the {e.label} is made for a whole field: give field_id=…")
            if pass_id or since is not None or until is not None:
                raise HTTPException(400, f"the {e.label} covers all the field's recordings: give field_id only")
            f = field_row(field_id)
            try:
                made = st.maps.get(st.engine, field_id, f["name"])
            except Unavailable as exc:
                raise not_found(f"the {e.label} is not available: {exc}") from None
            with tempfile.TemporaryDirectory(prefix="tlog-export-") as d:
                data = render_field_export(kind, made, Path(d))
            name = f"tlog-field{field_id}-{kind}{e.suffix}"
            return Response(data, media_type=e.media_type,
                            headers={"Content-Disposition": f'attachment; filename="{name}"'})  # fmt: skip
        if field_id is None and not pass_id:
            raise HTTPException(400, "say what to export: field_id=… or pass_id=…")
        if pass_id and any(not 1 <= i <= MAX_ID for i in pass_id):
            raise HTTPException(400, f"pass ids are between 1 and {MAX_ID}")
        if field_id is not None:
            field_known(field_id)
        rows = select_passes(st.engine, Selection(field_id, tuple(pass_id or ()), _ns(since), _ns(until)))
        if not rows:
            raise not_found("no passes match: nothing to export")
        data = render(e, st.engine, rows)
        what = f"field{field_id}" if field_id is not None else "passes-" + "-".join(map(str, (pass_id or [])[:5]))
        name = f"tlog-{what}-{kind}{e.suffix}"
        return Response(
            data, media_type=e.media_type, headers={"Content-Disposition": f'attachment; filename="{name}"'}
        )

    # --- the page ------------------------------------------------------------------

    @app.get("/", include_in_schema=False)
    def index() -> Response:
        page = (static_dir / "index.html").read_text(encoding="utf-8").replace("{{TLOG_VERSION}}", __version__)
        return HTMLResponse(page, headers={"Cache-Control": "no-cache"})

    app.mount("/static", StaticFiles(directory=static_dir), name="static")
    # a field's layer is megabytes of GeoJSON: compressed for a tablet on the cab's WiFi (level 1: cheap)
    app.add_middleware(GZipMiddleware, minimum_size=4096, compresslevel=1)

    # schemathesis and clients see the token requirement in the document
    if guarded:
        _add_bearer(app)
        return TokenGuard(app, options.token, UserTokens(options.users) if options.users is not None else None)
    return app


def _add_bearer(app: FastAPI) -> None:
    base = app.openapi

    def openapi() -> dict[str, Any]:
        doc = base()
        doc.setdefault("components", {}).setdefault("securitySchemes", {})["bearer"] = {
            "type": "http",
            "scheme": "bearer",
        }
        doc["security"] = [{"bearer": []}]
        return doc

    app.openapi = openapi  # type: ignore[method-assign]


#: the comparison's figures: (summary key, label, unit)
COMPARE_ROWS: tuple[tuple[str, str, str], ...] = (
    ("distance_m", "distance", "m"),
    ("duration_s", "duration", "s"),
    ("area_ha", "area", "ha"),
    ("speed_mean_m_s", "mean speed", "m/s"),
    ("set_depth_mm", "set depth", "mm"),
    ("depth_mm_mean", "depth (controller)", "mm"),
    ("aid_mm_mean", "AID mean", "mm"),
    ("aid_mm_std", "AID std", "mm"),
    ("iid_mm_mean", "IID mean", "mm"),
    ("in_band_share", "inside the band", "fraction"),
    ("fx_kn_mean", "draught Fx mean", "kN"),
    ("fx_kn_std", "draught Fx std", "kN"),
    ("specific_draught_kn_m", "specific draught", "kN/m"),
    ("soil_resistance_kn", "soil resistance", "kN"),
    ("slip_rear_mean", "rear slip", "fraction"),
    ("slip_front_mean", "front slip", "fraction"),
    ("fuel_l", "fuel", "L"),
    ("fuel_l_ha", "fuel per hectare", "L/ha"),
    ("drawbar_energy_kwh", "drawbar energy", "kWh"),
    ("drawbar_kwh_l", "drawbar energy per litre", "kWh/L"),
    ("dbp_kw_mean", "drawbar power", "kW"),
    ("pde_mean", "PDE", "fraction"),
    ("work_rate_ha_h", "work rate", "ha/h"),
    ("faults", "faults", ""),
)
