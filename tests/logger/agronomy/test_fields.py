"""Field boundaries and seasons: `tlog field import` from GeoJSON (in the
British National Grid, reprojected), GeoPackage, Shapefile and a hand-written
ISOXML TaskData; passes placed by where their track ran, not by the name
typed; layers clipped to the boundary; two seasons of one simulated field (the
second with the soil changed by a known amount in a known place) compared on
the page's difference map against the simulator's own truth of both."""

from __future__ import annotations

import json
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest
from typer.testing import CliRunner

from fieldsim import FieldSpec
from fieldsim.sensors import local_to_wgs84
from logger.cli import app

#: a long file: the test command starts it first (tests/conftest.py)
pytestmark = pytest.mark.slow

SEED, PASSES, LENGTH_M = 5, 4, 80.0
SPACING_M = FieldSpec().spacing_m
#: the second season's change: 50 % more soil resistance in a 12 m disc in the middle of the field
CHANGE = (LENGTH_M / 2, SPACING_M * (PASSES - 1) / 2, 12.0, 0.5)
SEASON_2 = "2027-06-01T06:00:00Z"


def _ring(x0: float, x1: float, y0: float, y1: float) -> tuple[np.ndarray, np.ndarray]:
    """(lat, lon) of a rectangle in the simulated field's local metres."""
    xs, ys = np.array([x0, x1, x1, x0, x0]), np.array([y0, y0, y1, y1, y0])
    return local_to_wgs84(FieldSpec(), xs, ys)


def _cli(*args: str) -> Any:
    r = CliRunner().invoke(app, list(args))
    assert r.exit_code == 0, r.output
    return r


def _isoxml(path: Path, lat: np.ndarray, lon: np.ndarray, hole: tuple[np.ndarray, np.ndarray] | None) -> Path:
    """A TaskData written by hand from ISO 11783-10's element names: a farm, a partfield with a boundary
    polygon (PLN type 1: LSG type 1 exterior, type 2 interior, PNT C north / D east) and a treatment zone
    polygon (type 2), which is not a boundary."""
    def pnts(la: np.ndarray, lo: np.ndarray) -> str:
        return "".join(f'<PNT A="2" C="{a:.9f}" D="{o:.9f}"/>' for a, o in zip(la, lo, strict=True))

    inner = f'<LSG A="2">{pnts(*hole)}</LSG>' if hole is not None else ""
    xml = (
        '<?xml version="1.0" encoding="UTF-8"?>\n'
        '<ISO11783_TaskData VersionMajor="4" VersionMinor="2" DataTransferOrigin="1">'
        '<FRM A="FRM1" B="Manor Farm"/>'
        '<PFD A="PFD1" C="strip-north" D="1000" F="FRM1">'
        f'<PLN A="1" B="boundary"><LSG A="1">{pnts(lat, lon)}</LSG>{inner}</PLN>'
        f'<PLN A="2" B="zone"><LSG A="1">{pnts(lat, lon)}</LSG></PLN>'
        "</PFD></ISO11783_TaskData>"
    )
    path.mkdir(parents=True, exist_ok=True)
    (path / "TASKDATA.XML").write_text(xml, encoding="utf-8")
    return path


def test_boundaries_from_every_format_give_the_same_field(tmp_path: Path) -> None:
    """One rectangle 90 m x 20 m written as GeoJSON in EPSG:27700, as GeoPackage and Shapefile in WGS84
    (pyogrio), and as ISOXML by hand: each read back to WGS84 with the same area (1800 m², to 0.5 %)."""
    import pyogrio.raw
    import shapely
    from pyproj import Transformer

    from logger.agronomy.fields import BoundaryFileError, read_boundary
    from processing.fields import area_ha

    lat, lon = _ring(-5.0, 85.0, -5.0, 15.0)
    poly = shapely.Polygon(np.column_stack((lon, lat)))
    e, n = Transformer.from_crs(4326, 27700, always_xy=True).transform(lon, lat)
    gj = tmp_path / "b.geojson"
    ring = [list(map(list, zip(e, n, strict=True)))]
    gj.write_text(json.dumps({
        "type": "FeatureCollection", "crs": {"type": "name", "properties": {"name": "urn:ogc:def:crs:EPSG::27700"}},
        "features": [{"type": "Feature", "properties": {}, "geometry": {"type": "Polygon", "coordinates": ring}},
                     {"type": "Feature", "properties": {}, "geometry": {"type": "Point", "coordinates": [e[0], n[0]]}}],
    }))  # fmt: skip
    files = {"geojson": gj}
    for driver, suffix in (("GPKG", ".gpkg"), ("ESRI Shapefile", ".shp")):
        p = tmp_path / f"b{suffix}"
        pyogrio.raw.write(p, np.array([shapely.to_wkb(poly)], dtype=object), [], [], driver=driver,
                          geometry_type="Polygon", crs="EPSG:4326")  # fmt: skip
        files[driver] = p
    files["isoxml"] = _isoxml(tmp_path / "TASKDATA", lat, lon, None)
    areas = {}
    for k, p in files.items():
        got = read_boundary(p)
        areas[k] = area_ha(got.wkt) * 10_000
        c = shapely.from_wkt(got.wkt).centroid
        assert c.x == pytest.approx(float(np.mean(lon[:4])), abs=2e-6) and c.y == pytest.approx(
            float(np.mean(lat[:4])), abs=2e-6), k
    assert all(a == pytest.approx(1800.0, rel=0.005) for a in areas.values()), areas
    assert read_boundary(gj).skipped == ["feature 1: a Point, not an area"]
    iso = read_boundary(files["isoxml"])
    assert iso.farm == "Manor Farm" and iso.name == "strip-north" and iso.polygons == 1
    assert any("polygon type '2'" in s for s in iso.skipped)
    (tmp_path / "bad.geojson").write_text('{"type":"FeatureCollection","features":[]}')
    with pytest.raises(BoundaryFileError, match="no polygon"):
        read_boundary(tmp_path / "bad.geojson")


def test_isoxml_holes_are_left_out_of_the_area(tmp_path: Path) -> None:
    from logger.agronomy.fields import read_boundary
    from processing.fields import area_ha

    lat, lon = _ring(0.0, 100.0, 0.0, 50.0)
    hole = _ring(40.0, 60.0, 20.0, 30.0)
    got = read_boundary(_isoxml(tmp_path / "T", lat, lon, hole))
    assert area_ha(got.wkt) * 10_000 == pytest.approx(5000.0 - 200.0, rel=0.005)


def _copy_db(src: Path, dst: Path) -> None:
    """A copy of a SQLite database through SQLite's backup: a plain file copy misses what is still in its
    write-ahead log while a connection to it is open."""
    import sqlite3

    with sqlite3.connect(src) as a, sqlite3.connect(dst) as b:
        a.backup(b)
    b.close()
    a.close()


@pytest.fixture(scope="module")
def two_seasons(tmp_path_factory: pytest.TempPathFactory, preset):  # type: ignore[no-untyped-def]
    """One simulated field (seed 5, four 80 m passes) worked twice into one summary database: in 2026 by
    the offline simulator, in 2027 by `tlog record --start-utc --soil-change` (the same seed, the soil
    changed by CHANGE), each typed as a field of another name; the simulator's truth of both seasons."""
    from logger.agronomy.feed import open_summary_log
    from logger.cli.common import sim_spec
    from logger.offline.simfile import write_simulated_recording
    from logger.runtime.record import RecordOptions
    from storage.mcap_io import WriterOptions

    root = tmp_path_factory.mktemp("seasons")
    db = root / "tlog.sqlite"
    opts = RecordOptions(root / "s1", writer=WriterOptions(fsync=False), min_free_bytes=0, field_name="typed-1",
                         db=str(db), summary_log=open_summary_log)  # fmt: skip
    s = write_simulated_recording(preset, sim_spec(preset, SEED, PASSES, LENGTH_M, "tlog"), 1e9, opts, tractor="t1")
    assert s.passes == PASSES and not s.db_error
    change = ",".join(f"{v:g}" for v in CHANGE)
    _cli("record", "--out", str(root / "s2"), "--db", str(db), "--speed", "0", "--seed", str(SEED), "--passes",
         str(PASSES), "--length", f"{LENGTH_M:g}", "--start-utc", SEASON_2, "--soil-change", change, "--field",
         "typed-2", "--no-display", "--no-fsync", "--no-info", "--min-free", "0", "--in-process")  # fmt: skip
    truth = {}
    for k, extra in (("a", []), ("b", ["--start-utc", SEASON_2, "--soil-change", change])):
        out = root / f"truth-{k}.geojson"
        _cli("sim", "truth", "--out", str(out), "--seed", str(SEED), "--passes", str(PASSES), "--length",
             f"{LENGTH_M:g}", *extra)  # fmt: skip
        truth[k] = json.loads(out.read_text())
    return SimpleNamespace(root=root, db=db, truth=truth)


def test_passes_go_to_the_field_they_ran_in_and_layers_are_clipped(two_seasons, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    """A boundary around the two southern passes only: those of both seasons are placed in it (whatever
    name was typed), the northern ones are outside every boundary; `tlog field list` gives the boundary's
    area, the worked area and both seasons; the field's layer holds only cells inside the boundary."""
    from starlette.testclient import TestClient

    from logger.agronomy.web.app import ServeOptions, create_app
    from processing.fields import inside
    from storage import summary_db as sdb

    db = tmp_path / "tlog.sqlite"
    _copy_db(two_seasons.db, db)
    lat, lon = _ring(-20.0, LENGTH_M + 20.0, -SPACING_M / 2, 1.5 * SPACING_M)
    gj = tmp_path / "south.geojson"
    gj.write_text(json.dumps({"type": "Feature", "properties": {}, "geometry": {
        "type": "Polygon", "coordinates": [list(map(list, zip(lon.tolist(), lat.tolist(), strict=True)))]}}))
    r = _cli("field", "import", str(gj), "--name", "south", "--farm", "Manor", "--db", str(db))
    assert f"{2 * PASSES} passes placed by where they ran: 4 in south, 4 outside every boundary" in r.output
    listed = json.loads(_cli("field", "list", "--db", str(db), "--json").output)
    by = {f["label"]: f for f in listed["fields"]}
    south = by["south"]
    area = (LENGTH_M + 40.0) * 2 * SPACING_M / 10_000
    assert south["farm"] == "Manor" and south["area_ha"] == pytest.approx(area, rel=0.01)
    assert [s["season"] for s in south["seasons"]] == [2026, 2027] and [s["passes"] for s in south["seasons"]] == [2, 2]
    assert by["(outside every boundary)"]["passes"] == 4 and by["typed-1"]["passes"] == 0
    passes = sdb.list_passes(sdb.open_db(db))
    for p in passes:
        north = p["start_lat_deg"] > float(lat[2])
        assert (p["field"] is None) == north, p["number"]
    # the worked area is the passes' (all inside, so their own area), not the boundary's
    assert south["worked_area_ha"] == pytest.approx(sum(p["area_ha"] for p in passes if p["field"] == "south"))
    fid = south["id"]
    with TestClient(create_app(ServeOptions(db=str(db)))) as c:
        layer = c.get(f"/api/v1/fields/{fid}/layers/soil-resistance").json()
        mids = np.array([np.mean(f["geometry"]["coordinates"][0][:4], axis=0) for f in layer["features"]])
        (wkt,) = [r["boundary_wkt"] for r in sdb.list_field_rows(sdb.open_db(db)) if r["name"] == "south"]
        assert mids.size and inside(wkt, mids[:, 1], mids[:, 0]).all()
        b = c.get(f"/api/v1/fields/{fid}/boundary").json()
        assert b["count"] == 1 and b["features"][0]["properties"]["area_ha"] == pytest.approx(area, rel=0.01)


def test_the_season_difference_finds_the_change_put_in(two_seasons, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    """The page's difference map of 2027 − 2026 against the simulator's truth of both seasons: its
    coloured squares (|B − A| larger than the combined kriging error) lie where the truth changed, the
    disc's middle is coloured, and there the map's difference is the truth's within 30 %."""
    from starlette.testclient import TestClient

    from logger.agronomy.web.app import ServeOptions, create_app

    db = tmp_path / "tlog.sqlite"
    _copy_db(two_seasons.db, db)
    lat, lon = _ring(-20.0, LENGTH_M + 20.0, -10.0, PASSES * SPACING_M + 10.0)
    gj = tmp_path / "all.geojson"
    gj.write_text(json.dumps({"type": "Polygon", "coordinates": [
        list(map(list, zip(lon.tolist(), lat.tolist(), strict=True)))]}))
    _cli("field", "import", str(gj), "--name", "whole", "--db", str(db))
    grid = {}
    for k in ("a", "b"):
        pts = [f for f in two_seasons.truth[k]["features"] if f["properties"]["kind"] == "grid"]
        grid[k] = (np.array([f["geometry"]["coordinates"] for f in pts]),
                   np.array([f["properties"]["soil_resistance_kn"] for f in pts]))  # fmt: skip
    assert np.allclose(grid["a"][0], grid["b"][0])
    true_diff = grid["b"][1] - grid["a"][1]
    xy = grid["a"][0]
    (centre,) = [f for f in two_seasons.truth["b"]["features"] if f["properties"]["kind"] == "soil_change"]
    with TestClient(create_app(ServeOptions(db=str(db)))) as c:
        (field,) = [f for f in c.get("/api/v1/fields").json() if f["name"] == "whole"]
        assert [s["season"] for s in field["seasons"]] == [2026, 2027]
        d = c.get(f"/api/v1/fields/{field['id']}/seasons/difference", params={"a": 2026, "b": 2027}).json()
    assert d["nodes"] > 30 and "kriging" in d["method_a"] and "kriging" in d["method_b"]
    from processing.geo import to_local

    clat, clon = centre["geometry"]["coordinates"][1], centre["geometry"]["coordinates"][0]
    sig, diff, truth_at, dist = [], [], [], []
    tx, ty = to_local(xy[:, 1], xy[:, 0], clat, clon)
    for f in d["features"]:
        mlon, mlat = np.mean(f["geometry"]["coordinates"][0][:4], axis=0)
        e, n = to_local(np.array([mlat]), np.array([mlon]), clat, clon)
        i = int(np.argmin((tx - e[0]) ** 2 + (ty - n[0]) ** 2))
        sig.append(f["properties"]["significant"])
        diff.append(f["properties"]["diff"])
        truth_at.append(true_diff[i])
        dist.append(float(np.hypot(e[0], n[0])))
    sig_a, diff_a, truth_a, dist_a = np.array(sig), np.array(diff), np.array(truth_at), np.array(dist)
    radius = CHANGE[2]
    mid = dist_a <= radius - 4.0
    far = dist_a > radius + 10.0
    print(f"season difference: {sig_a.size} squares, {int(sig_a.sum())} coloured; coloured within 5 m of the disc "
          f"{(dist_a[sig_a] <= radius + 5.0).mean():.2f}; far squares coloured {sig_a[far].mean():.2f} of "
          f"{int(far.sum())}; middle coloured {sig_a[mid].mean():.2f} of {int(mid.sum())}; middle mean difference "
          f"{np.mean(diff_a[mid]):.2f} kN, truth {np.mean(truth_a[mid]):.2f} kN")
    # where the soil did not change (beyond the disc and the kriging's reach of it), little is coloured
    assert far.sum() >= 10 and sig_a[far].mean() <= 0.2, (far.sum(), sig_a[far].mean())
    # the coloured squares lie in or near the changed disc
    assert sig_a.sum() >= 5 and (dist_a[sig_a] <= radius + 5.0).mean() >= 0.8
    # the disc's middle is coloured, with the truth's change (+50 % of the soil there) within 30 %
    assert mid.sum() >= 4 and sig_a[mid].mean() >= 0.75
    assert float(np.mean(diff_a[mid])) == pytest.approx(float(np.mean(truth_a[mid])), rel=0.3)


def test_a_file_without_a_boundary_is_refused_saying_why(tmp_path: Path) -> None:
    """Not a vector file; a Shapefile without its .prj (no CRS); ISOXML with only a treatment zone: each
    refused with its reason, the database untouched."""
    import pyogrio.raw
    import shapely

    from storage import summary_db as sdb

    db = tmp_path / "tlog.sqlite"
    sdb.open_db(db).dispose()
    (tmp_path / "notes.txt").write_text("not a boundary")
    lat, lon = _ring(0.0, 50.0, 0.0, 20.0)
    shp = tmp_path / "b.shp"
    pyogrio.raw.write(shp, np.array([shapely.to_wkb(shapely.Polygon(np.column_stack((lon, lat))))], dtype=object),
                      [], [], driver="ESRI Shapefile", geometry_type="Polygon", crs="EPSG:4326")  # fmt: skip
    shp.with_suffix(".prj").unlink()
    iso = _isoxml(tmp_path / "T", lat, lon, None)
    xml = (iso / "TASKDATA.XML").read_text().replace('<PLN A="1"', '<PLN A="3"')
    (iso / "TASKDATA.XML").write_text(xml)
    for path, why in ((tmp_path / "notes.txt", "cannot read it as a vector file"),
                      (shp, "no coordinate reference system"), (iso, "no boundary polygon (PLN type 1)")):  # fmt: skip
        r = CliRunner().invoke(app, ["field", "import", str(path), "--name", "x", "--db", str(db)])
        assert r.exit_code == 1 and why in r.output, (path, r.output)
    assert sdb.list_field_rows(sdb.open_db(db)) == []
