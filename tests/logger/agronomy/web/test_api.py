"""The web app's JSON API over the synthetic season (values known by construction)."""

from __future__ import annotations

import json
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

from processing.geo import to_local

API = "/api/v1"


def _fields(client: Any) -> dict[str, dict[str, Any]]:
    r = client.get(f"{API}/fields")
    assert r.status_code == 200
    return {f["label"]: f for f in r.json()}


def test_fields_count_their_passes_and_list_the_passes_without_a_field(client: Any, season: SimpleNamespace) -> None:
    f = _fields(client)
    assert set(f) == {"north-7", "home", "(no field)"}
    assert f["north-7"]["passes"] == 8 and f["home"]["passes"] == 2 and f["(no field)"]["passes"] == 1
    assert f["(no field)"]["id"] == 0
    assert f["north-7"]["first_utc"].startswith("2025-06-01") and f["north-7"]["last_utc"].startswith("2026-06-02")
    (lat_lo, lon_lo), (_lat_hi, lon_hi) = f["north-7"]["bounds"]
    assert lat_lo == pytest.approx(season.lat0) and lon_lo == pytest.approx(season.lon0) and lon_hi > lon_lo
    d = client.get(f"{API}/fields/{f['north-7']['id']}").json()
    assert d["seasons"] == [2025, 2026]
    layers = {x["name"]: x for x in d["layers"]}
    assert layers["soil-resistance"]["available"] and layers["soil-resistance"]["cells"] == 8 * 20
    # no cell has a roughness: greyed out, saying why; zones and micro-relief are surfaces only
    assert not layers["roughness"]["available"] and "no cell" in layers["roughness"]["reason"]
    for name in ("zones", "micro-relief"):
        assert not layers[name]["available"] and "surface only" in layers[name]["reason"]
        assert layers[name]["surface"] and layers[name]["surface_available"]  # its recordings are at hand
    assert not layers["draught"]["surface"] and not layers["draught"]["surface_available"]
    # the field whose recording is absent: no surface, saying which file and where it was looked for
    home = client.get(f"{API}/fields/{f['home']['id']}").json()
    why = {x["name"]: x for x in home["layers"]}["zones"]["surface_reason"]
    assert "tlog_shome.mcap not found" in why and str(season.folder) in why


def _ids(r: Any) -> list[int]:
    assert r.status_code == 200, r.text
    return [p["id"] for p in r.json()["passes"]]


def test_pass_list_filters_like_the_api_says(client: Any, season: SimpleNamespace) -> None:
    info = season.info
    north = _fields(client)["north-7"]["id"]

    def expect(pred: Any) -> list[int]:
        return sorted((i for i, v in info.items() if pred(v)), key=lambda i: (info[i]["t0"], i))

    assert _ids(client.get(f"{API}/passes", params={"field_id": north})) == expect(lambda v: v["field"] == "north-7")
    assert _ids(client.get(f"{API}/passes", params={"field": "home"})) == expect(lambda v: v["field"] == "home")
    assert _ids(client.get(f"{API}/passes", params={"field_id": 0})) == expect(lambda v: v["field"] == "")
    assert _ids(client.get(f"{API}/passes", params={"since": "2026-01-01"})) == expect(lambda v: v["season"] == 2)
    assert _ids(client.get(f"{API}/passes", params={"until": "2026-01-01T00:00:00Z"})) == expect(
        lambda v: v["season"] == 1
    )
    assert _ids(client.get(f"{API}/passes", params={"mode": "fuel"})) == expect(lambda v: v["mode"] == "fuel")
    band = {"set_depth_min_mm": 320, "set_depth_max_mm": 380}
    assert _ids(client.get(f"{API}/passes", params=band)) == expect(lambda v: 320 <= v["set"] <= 380)
    # mean depth is set - 10 + line: the 400 mm passes on lines 2 and 3
    got = _ids(client.get(f"{API}/passes", params={"depth_min_mm": 391.5}))
    assert got == expect(lambda v: v["set"] - 10 + v["line"] >= 391.5)
    assert len(got) == 2
    # the hitch comes from each recording's metadata; where the file is absent it is unknown
    assert _ids(client.get(f"{API}/passes", params={"hitch": "draught"})) == expect(lambda v: v["hitch"] == "draught")
    assert _ids(client.get(f"{API}/passes", params={"hitch": "unknown"})) == expect(lambda v: not v["present"])
    assert _ids(client.get(f"{API}/passes", params={"hitch": "mixed"})) == []


def test_pass_list_sorts_and_pages(client: Any, season: SimpleNamespace) -> None:
    info = season.info
    by_fx = sorted(info, key=lambda i: (-info[i]["fx"], -i))
    assert _ids(client.get(f"{API}/passes", params={"sort": "fx_kn_mean", "order": "desc"})) == by_fx
    r = client.get(f"{API}/passes", params={"sort": "fx_kn_mean", "order": "desc", "limit": 3, "offset": 2}).json()
    assert r["total"] == len(info) and [p["id"] for p in r["passes"]] == by_fx[2:5]
    by_field = _ids(client.get(f"{API}/passes", params={"sort": "field", "limit": 100}))
    names = [info[i]["field"] for i in by_field]
    assert names == sorted(names, key=lambda n: (n != "", n)) or names == sorted(names)
    row = client.get(f"{API}/passes", params={"limit": 1}).json()["passes"][0]
    assert row["start_utc"].endswith("Z") and row["hitch"] in ("tlog", "draught", "position", "mixed", "unknown")


def test_a_pass_comes_with_its_time_series_from_the_recording(client: Any, season: SimpleNamespace) -> None:
    pid = season.ids[("north-7", 1, 2)]
    v = season.info[pid]
    d = client.get(f"{API}/passes/{pid}", params={"points": 10}).json()
    s = d["summary"]
    assert s["id"] == pid and s["fx_kn_mean"] == v["fx"] and s["work_mode"] == "depth" and s["hitch"] == "draught"
    # depth mode: ±20 mm about the set depth (README)
    assert (s["band_lo_mm"], s["band_hi_mm"]) == (280.0, 320.0)
    ser = d["series"]
    assert ser["available"] and ser["points"] == 10
    n = int((v["t1"] - v["t0"]) / 1e9 * season.rate_hz) + 1
    assert ser["samples"] == n
    # the file's k-th derived sample has fx = season.fx_at(k); the second pass starts after the first's n samples
    k = np.arange(n) + n
    fx = season.fx_at(0) + 0.01 * k
    buckets = np.array_split(fx, 10)
    assert ser["fx_kn"] == pytest.approx([b.mean() for b in buckets], abs=0.02)
    assert ser["fx_kn_min"][0] == pytest.approx(fx[0], abs=1e-3) and ser["fx_kn_max"][-1] == pytest.approx(
        fx[-1], abs=1e-3
    )
    assert ser["depth_mm"] == pytest.approx([305.0] * 10) and ser["band_lo_mm"] == pytest.approx([280.0] * 10)
    # distance: speed x interval, season.length_m over the pass
    assert ser["distance_m"][-1] == pytest.approx(season.length_m * 0.95, rel=0.05)
    assert ser["t_s"][0] == pytest.approx(3.0, abs=0.1)
    assert d["files"] == [{"id": s["recording_id"], "name": "tlog_s2025.mcap", "index": 0, "found": True}]


def test_a_pass_whose_recording_is_absent_has_its_summary_and_says_why_there_is_no_series(
    client: Any, season: SimpleNamespace
) -> None:
    pid = season.ids[("home", 2, 1)]
    d = client.get(f"{API}/passes/{pid}").json()
    assert d["summary"]["fx_kn_mean"] == 19.0 and d["summary"]["hitch"] == "unknown"
    assert d["series"]["available"] is False
    assert "tlog_shome.mcap not found" in d["series"]["reason"] and str(season.folder) in d["series"]["reason"]
    assert d["files"][0]["found"] is False


def _layer(client: Any, url: str, tmp_path: Path, **params: Any) -> tuple[dict[str, Any], Any]:
    import pyogrio

    r = client.get(url, params=params)
    assert r.status_code == 200, r.text
    assert r.headers["content-type"].startswith("application/geo+json")
    p = tmp_path / "layer.geojson"
    p.write_bytes(r.content)
    meta = json.loads(r.content)
    if not meta["features"]:
        return meta, None
    return meta, pyogrio.raw.read(p)


def test_a_field_layer_is_geojson_gdal_reads_with_each_cells_value_and_confidence(
    client: Any, season: SimpleNamespace, tmp_path: Path
) -> None:
    north = _fields(client)["north-7"]["id"]
    meta, (_m, _fids, _geom, cols) = _layer(client, f"{API}/fields/{north}/layers/soil-resistance", tmp_path,
                                    since="2026-01-01")  # fmt: skip
    assert meta["layer"] == "soil-resistance" and meta["unit"] == "kN" and meta["count"] == 4 * 20
    names = list(_m["fields"])
    values = np.asarray(cols[names.index("value")], dtype=float)
    samples = np.asarray(cols[names.index("samples")])
    cell = np.asarray(cols[names.index("cell_index")])
    # the second season's values, by cell: the ramp + 3 kN; confidence: the cell's samples
    assert values == pytest.approx([season.soil((i + 0.5) * 5.0, 2) for i in cell])
    assert samples.tolist() == (30 + cell).tolist()
    lo, hi = meta["range"]
    assert lo == pytest.approx(np.percentile(values, 2)) and hi == pytest.approx(np.percentile(values, 98))


def test_the_cells_layer_rectangles_are_as_wide_as_the_implement(client: Any, season: SimpleNamespace) -> None:
    pid = season.ids[("north-7", 1, 1)]
    fc = client.get(f"{API}/passes/{pid}/cells", params={"layer": "depth"}).json()
    assert fc["count"] == 20 and fc["unplaced"] == 0
    ring = np.array(fc["features"][3]["geometry"]["coordinates"][0])
    e, n = to_local(ring[:, 1], ring[:, 0], season.lat0, season.lon0)
    sides = np.hypot(np.diff(e), np.diff(n))
    assert sorted(sides.round(2).tolist()) == pytest.approx([season.width_m, season.width_m, 5.0, 5.0], abs=0.01)
    # counter-clockwise (RFC 7946): positive shoelace area
    assert 0.5 * np.sum(e[:-1] * n[1:] - e[1:] * n[:-1]) > 0
    assert fc["features"][3]["properties"]["value"] == 303.0


def test_cells_without_a_position_are_counted_not_drawn(client: Any, season: SimpleNamespace) -> None:
    fc = client.get(f"{API}/fields/0/layers/depth").json()
    assert fc["features"] == [] and fc["unplaced"] == 20 and fc["count"] == 0


def test_unavailable_layers_and_unknown_things_are_404_with_a_message(client: Any) -> None:
    r = client.get(f"{API}/fields/1/layers/zones")
    assert r.status_code == 404 and "surface only" in r.json()["detail"]
    # the synthetic recordings have no GNSS: the maps say they cannot be made, and why
    r = client.get(f"{API}/fields/1/surfaces/soil-resistance")
    assert r.status_code == 404 and "cannot be made from its recordings" in r.json()["detail"]
    r = client.get(f"{API}/fields/1/surfaces/draught")
    assert r.status_code == 422
    r = client.get(f"{API}/fields/999/layers/depth")
    assert r.status_code == 404 and "no field 999" in r.json()["detail"]
    r = client.get(f"{API}/passes/424242")
    assert r.status_code == 404 and "no pass 424242" in r.json()["detail"]


def test_pass_outlines_are_one_line_per_placed_pass(client: Any, season: SimpleNamespace) -> None:
    north = _fields(client)["north-7"]["id"]
    fc = client.get(f"{API}/fields/{north}/outlines").json()
    assert fc["count"] == 8
    f0 = fc["features"][0]
    assert f0["geometry"]["type"] == "LineString" and len(f0["geometry"]["coordinates"]) == 21
    assert {f["properties"]["id"] for f in fc["features"]} == {
        i for i, v in season.info.items() if v["field"] == "north-7"
    }


def test_compare_puts_summaries_side_by_side_with_differences_from_the_first(
    client: Any, season: SimpleNamespace
) -> None:
    a, b = season.ids[("north-7", 1, 1)], season.ids[("north-7", 2, 1)]
    d = client.get(f"{API}/compare", params=[("ids", a), ("ids", b)]).json()
    assert [p["id"] for p in d["passes"]] == [a, b]
    rows = {r["key"]: r for r in d["rows"]}
    assert rows["fx_kn_mean"]["values"] == [21.0, 30.0] and rows["fx_kn_mean"]["diff"] == [0.0, 9.0]
    assert rows["set_depth_mm"]["diff"] == [0.0, 100.0]
    assert client.get(f"{API}/compare", params={"ids": a}).status_code == 422
    r = client.get(f"{API}/compare", params=[("ids", a), ("ids", 999_999)])
    assert r.status_code == 404 and "999999" in r.json()["detail"]


def test_the_difference_map_of_two_seasons_shows_the_3_kn_between_them(client: Any, season: SimpleNamespace) -> None:
    north = _fields(client)["north-7"]["id"]
    fc = client.get(f"{API}/compare/difference",
                    params={"field_id": north, "a_year": 2025, "b_year": 2026, "grid_m": 5}).json()  # fmt: skip
    diffs = [f["properties"]["diff"] for f in fc["features"]]
    assert len(diffs) == fc["stats"]["shared_squares"] >= 20
    assert diffs == pytest.approx([3.0] * len(diffs), abs=1e-6)
    assert fc["stats"]["mean_diff"] == pytest.approx(3.0) and fc["a"] == "season 2025"
    # the same with pass ids: season one's first line against season two's
    a, b = season.ids[("north-7", 1, 1)], season.ids[("north-7", 2, 1)]
    fc = client.get(f"{API}/compare/difference", params=[("a", a), ("b", b), ("layer", "depth")]).json()
    assert fc["features"] and all(abs(f["properties"]["diff"]) < 1e-9 for f in fc["features"])
    r = client.get(f"{API}/compare/difference", params={"a": a})
    assert r.status_code == 400 and "two sets" in r.json()["detail"]


def test_exports_download_and_read_back_with_gdal(client: Any, season: SimpleNamespace, tmp_path: Path) -> None:
    import pyogrio

    north = _fields(client)["north-7"]["id"]
    kinds = {e["kind"]: e for e in client.get(f"{API}/exports").json()}
    assert all(e["available"] for e in kinds.values())
    assert {k for k, e in kinds.items() if e["scope"] == "field"} == {"gpkg", "geotiff", "isoxml", "variograms"}
    r = client.get(f"{API}/exports/cells-gpkg", params={"field_id": north})
    assert r.status_code == 200 and "attachment" in r.headers["content-disposition"]
    p = tmp_path / "x.gpkg"
    p.write_bytes(r.content)
    layers = dict(pyogrio.list_layers(p).tolist())
    assert layers == {"cells": "Polygon", "passes": "LineString"}
    meta, _fids, _geom, cols = pyogrio.raw.read(p, layer="cells")
    names = list(meta["fields"])
    assert len(cols[0]) == 8 * 20 and meta["crs"] == "EPSG:4326"
    sr = np.asarray(cols[names.index("soil_resistance_kn")], dtype=float)
    season_col = np.asarray(cols[names.index("pass_id")])
    expect = [season.soil((c + 0.5) * 5.0, season.info[int(pid)]["season"])
              for pid, c in zip(season_col, cols[names.index("cell_index")], strict=True)]  # fmt: skip
    assert sr == pytest.approx(expect)
    pmeta, _f, _g, pcols = pyogrio.raw.read(p, layer="passes")
    pn = list(pmeta["fields"])
    assert sorted(np.asarray(pcols[pn.index("fx_kn_mean")], dtype=float).tolist()) == sorted(
        v["fx"] for v in season.info.values() if v["field"] == "north-7"
    )
    g = client.get(f"{API}/exports/geojson", params={"pass_id": season.ids[("north-7", 1, 1)]})
    (tmp_path / "x.geojson").write_bytes(g.content)
    assert pyogrio.read_info(tmp_path / "x.geojson")["features"] == 20
    csv_text = client.get(f"{API}/exports/passes-csv", params={"field_id": north}).text
    assert len(csv_text.strip().splitlines()) == 1 + 8
    # a field's maps: the whole field only, and here they cannot be made (no GNSS in the synthetic files)
    r = client.get(f"{API}/exports/isoxml", params={"field_id": north})
    assert r.status_code == 404 and "cannot be made from its recordings" in r.json()["detail"]
    r = client.get(f"{API}/exports/gpkg", params={"pass_id": 1})
    assert r.status_code == 400 and "whole field" in r.json()["detail"]
    r = client.get(f"{API}/exports/geotiff", params={"field_id": north, "since": "2026-01-01"})
    assert r.status_code == 400 and "field_id only" in r.json()["detail"]
    r = client.get(f"{API}/exports/cells-gpkg")
    assert r.status_code == 400 and "field_id" in r.json()["detail"]


@pytest.mark.parametrize(
    "url",
    [
        "/passes/abc", "/passes/0", "/passes?limit=0", "/passes?limit=abc", "/passes?since=yesterday",
        "/passes?mode=plough", "/passes?sort=nothing", "/passes?hitch=auto", "/fields/-1", "/fields/x/layers/depth",
        "/fields/1/layers/nothing", "/passes?depth_min_mm=nan", "/compare?ids=1&ids=x", "/passes/1?points=-5",
        "/passes?offset=99999999999999999999", "/compare/difference?a=1&b=2&grid_m=0",
    ],
)  # fmt: skip
def test_bad_values_get_a_4xx_with_a_message_never_a_trace(client: Any, url: str) -> None:
    r = client.get(API + url)
    assert 400 <= r.status_code < 500, r.text
    body = r.json()
    text = body.get("error") or body.get("detail")
    assert isinstance(text, str) and text
    assert "Traceback" not in r.text and 'File "' not in r.text


def test_unknown_paths_and_methods_are_4xx_json(client: Any) -> None:
    r = client.get("/api/v2/passes")
    assert r.status_code == 404 and "/api/v1/" in r.json()["detail"]
    r = client.post(f"{API}/passes")
    assert r.status_code == 405 and "GET" in r.json()["detail"]


def test_the_page_and_its_static_files_are_served_from_the_package(client: Any) -> None:
    r = client.get("/")
    assert r.status_code == 200 and "<html" in r.text.lower()
    assert client.get("/static/vendor/leaflet/leaflet.js").status_code == 200
    assert "BSD" in client.get("/static/vendor/leaflet/LICENSE").text
    assert client.get("/api/v1/openapi.json").json()["info"]["title"] == "tlog"
    # no CDN-served API docs
    assert client.get("/docs").status_code == 404


def test_the_database_is_opened_read_only(season: SimpleNamespace) -> None:
    from sqlalchemy import text
    from sqlalchemy.exc import OperationalError

    from logger.agronomy.web.db import readonly_engine

    engine = readonly_engine(season.db)
    with engine.connect() as c:
        assert c.execute(text("SELECT count(*) FROM pass")).scalar() == len(season.info)
        with pytest.raises(OperationalError, match=r"readonly|read-only|query_only"):
            c.execute(text("DELETE FROM pass"))
        with pytest.raises(OperationalError):
            c.execute(text("PRAGMA journal_mode=DELETE")).all()
    engine.dispose()


def test_a_missing_or_foreign_database_is_a_clear_error(tmp_path: Path) -> None:
    import sqlite3

    from logger.agronomy.web.db import ServeError, readonly_engine

    with pytest.raises(ServeError, match="no summary database at"):
        readonly_engine(tmp_path / "none.sqlite")
    other = tmp_path / "other.sqlite"
    sqlite3.connect(other).execute("CREATE TABLE t(a)").connection.commit()
    with pytest.raises(ServeError, match="not a tlog summary database"):
        readonly_engine(other)
