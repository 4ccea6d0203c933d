"""The web app over PostgreSQL: the same synthetic season copied into a
throwaway PostgreSQL database answers as over SQLite, and the server's
sessions there are read-only."""

from __future__ import annotations

from types import SimpleNamespace
from typing import Any

import pytest


@pytest.fixture()
def pg_season(pg_url: str, season: SimpleNamespace) -> str:
    from sqlalchemy import insert

    from storage import summary_db as sdb

    src, dst = sdb.open_db(season.db), sdb.open_db(pg_url)
    rows = sdb.dump(src)
    with dst.begin() as c:
        for t in (sdb.fields_t, sdb.recordings_t, sdb.passes_t, sdb.cells_t):
            cols = list(t.c.keys())
            c.execute(insert(t), [dict(zip(cols, r, strict=True)) for r in rows[t.name]])
    src.dispose()
    dst.dispose()
    return pg_url


def test_postgresql_answers_as_sqlite_does(pg_season: str, season: SimpleNamespace, client: Any) -> None:
    from starlette.testclient import TestClient

    from logger.agronomy.web.app import ServeOptions, create_app

    with TestClient(create_app(ServeOptions(db=pg_season, recordings=season.folder))) as pg:
        assert pg.get("/api/v1/info").json()["dialect"] == "postgresql"
        for url, params in [
            ("/api/v1/fields", {}),
            ("/api/v1/fields/1", {}),
            ("/api/v1/passes", {"sort": "fx_kn_mean", "order": "desc", "hitch": "draught"}),
            ("/api/v1/passes", {"since": "2026-01-01", "set_depth_min_mm": 320, "depth_max_mm": 400}),
            ("/api/v1/sessions", {}),
            ("/api/v1/fields/1/layers/soil-resistance", {}),
            ("/api/v1/fields/1/outlines", {}),
            ("/api/v1/compare/difference", {"field_id": 1, "a_year": 2025, "b_year": 2026}),
            ("/api/v1/compare", {"ids": [1, 5]}),
            (f"/api/v1/passes/{season.ids[('north-7', 1, 2)]}", {"points": 20}),
        ]:
            a, b = client.get(url, params=params), pg.get(url, params=params)
            assert a.status_code == b.status_code == 200, (url, b.text)
            ja, jb = a.json(), b.json()
            if url == "/api/v1/info":
                continue
            assert _rounded(jb) == _rounded(ja), url
        fc = pg.get("/api/v1/compare/difference", params={"field_id": 1, "a_year": 2025, "b_year": 2026}).json()
        assert fc["stats"]["mean_diff"] == pytest.approx(3.0)


def _rounded(o: Any) -> Any:
    """Floats to 9 significant digits (PostgreSQL and SQLite sum in different orders)."""
    if isinstance(o, float):
        return float(f"{o:.9g}")
    if isinstance(o, dict):
        return {k: _rounded(v) for k, v in o.items() if k not in ("database", "dialect")}
    if isinstance(o, list):
        return [_rounded(v) for v in o]
    return o


def test_the_servers_postgresql_sessions_are_read_only(pg_season: str) -> None:
    from sqlalchemy import text
    from sqlalchemy.exc import DBAPIError

    from logger.agronomy.web.db import readonly_engine

    engine = readonly_engine(pg_season)
    with engine.connect() as c:
        assert c.execute(text("SELECT count(*) FROM pass")).scalar() > 0
        with pytest.raises(DBAPIError, match="read-only"):
            c.execute(text("DELETE FROM cell"))
    engine.dispose()
