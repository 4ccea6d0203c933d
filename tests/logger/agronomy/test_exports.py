"""Each export read back by software nobody here wrote: GDAL (pyogrio,
rasterio) for the GeoPackage and GeoTIFFs, Pillow for the variogram picture,
dev4Agriculture's isoxml (npm, run with node) for the ISOXML TaskData."""

from __future__ import annotations

import datetime as dt
import json
import shutil
import struct
import subprocess
from pathlib import Path

import numpy as np
import pytest

from logger.agronomy.exports import DRAUGHT_DDI, write_geopackage, write_geotiffs, write_taskdata, write_variogram_png
from processing.maps import map_field
from processing.maps.projection import from_utm

JS = Path(__file__).resolve().parents[2] / "js"


@pytest.fixture(scope="module")
def field(synth_field):  # type: ignore[no-untyped-def]
    samples, _truth = synth_field(passes=6, length_m=90.0)
    samples.fuel_l_h = np.full(len(samples), 21.6)  # 6000 mm^3/s
    samples.hdop = np.full(len(samples), 0.8)
    samples.satellites = np.full(len(samples), 14)
    return samples, map_field(samples)


def _rings(wkb: bytes) -> list[np.ndarray]:
    order, kind, n = struct.unpack_from("<BII", wkb, 0)
    assert order == 1 and kind == 3
    pos, rings = 9, []
    for _ in range(n):
        (m,) = struct.unpack_from("<I", wkb, pos)
        rings.append(np.frombuffer(wkb, "<f8", 2 * m, pos + 4).reshape(m, 2))
        pos += 4 + 16 * m
    return rings


def _area(ring: np.ndarray) -> float:
    x, y = ring[:, 0] - ring[0, 0], ring[:, 1] - ring[0, 1]  # about a corner: UTM products lose digits
    return 0.5 * float(np.sum(x[:-1] * y[1:] - x[1:] * y[:-1]))


def test_geopackage_reads_back_with_gdal(field, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    import pyogrio
    from pyogrio.raw import read

    _samples, maps = field
    path = tmp_path / "north7.gpkg"
    counts = write_geopackage(maps, path)
    layers = dict(pyogrio.list_layers(path))
    assert layers == {"cells": "Polygon", "surface_points": "Point", "zones": "MultiPolygon", "provenance": None}
    info = pyogrio.read_info(path, layer="cells")
    assert info["crs"] == f"EPSG:{maps.epsg}" and info["features"] == counts["cells"]
    meta = info["layer_metadata"]
    assert meta["tlog_exponent"] == f"{maps.exponent.exponent:.4f}"
    assert meta["tlog_cleaning"].startswith("kept ")
    assert "kriging" in meta["tlog_method_soil_resistance"] or "idw" in meta["tlog_method_soil_resistance"]
    _m, _fids, geoms, fields = read(path, layer="cells")
    names = list(info["fields"])
    col = {n: fields[i] for i, n in enumerate(names)}
    placed = np.isfinite(maps.cells["e0_m"])
    assert np.allclose(col["resistance_kn"], maps.cells["resistance_kn"][placed], equal_nan=True)
    assert list(col["confidence"]) == list(maps.cells["confidence"][placed])
    assert set(col["depth_source"]) <= {"depth-wheel", "predicted", "mixed", "none"}
    for k in ("samples", "kept", "resistance_sd_kn", "fix_quality", "rtk_share", "faults_seen", "exponent_source"):
        assert k in col
    # each cell is the rectangle the implement worked: counter-clockwise, its length x 3.3 m
    long = maps.cells["length_m"][placed] > 1.0
    areas = np.array([_area(_rings(g)[0]) for g in geoms])
    assert (areas > 0).all()
    assert np.allclose(areas[long], maps.cells["length_m"][placed][long] * 3.3, rtol=1e-6)
    zinfo = pyogrio.read_info(path, layer="zones")
    assert zinfo["features"] == 3
    _m, _fids, _g, zf = read(path, layer="zones")
    zcol = dict(zip(zinfo["fields"], zf, strict=True))
    assert list(zcol["zone"]) == [1, 2, 3]
    assert zcol["soil_resistance_mean"][0] < zcol["soil_resistance_mean"][2]
    pinfo = pyogrio.read_info(path, layer="surface_points")
    anywhere = np.any([np.isfinite(x.values) for x in maps.surfaces.values()], axis=0)
    assert pinfo["features"] == int(anywhere.sum())
    assert "soil_resistance_se" in list(pinfo["fields"]) and "zone" in list(pinfo["fields"])
    _m, _fids, _g, prov = read(path, layer="provenance", read_geometry=False)
    table = dict(zip(prov[0], prov[1], strict=True))
    assert table["tlog_exponent_source"] == maps.exponent.source


def test_geotiffs_read_back_with_gdal(field, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    import rasterio

    _samples, maps = field
    paths = write_geotiffs(maps, tmp_path / "tif")
    assert {p.stem for p in paths} == {*maps.surfaces, "zones"}
    s = maps.surfaces["soil_resistance"]
    with rasterio.open(tmp_path / "tif" / "soil_resistance.tif") as src:
        assert src.crs.to_epsg() == maps.epsg and src.count == 2
        assert src.res == (2.0, 2.0)
        assert src.transform.c == maps.grid.x0_m and src.transform.f == maps.grid.y0_m
        v, se = src.read(1), src.read(2)
        tags = src.tags()
    assert np.allclose(v, s.values.astype(np.float32), equal_nan=True)
    assert np.allclose(se, s.stderr.astype(np.float32), equal_nan=True)
    assert tags["method"] == s.method and tags["tlog_exponent"] == f"{maps.exponent.exponent:.4f}"
    assert tags["unit"] == "kN" and "tlog_cleaning" in tags
    with rasterio.open(tmp_path / "tif" / "zones.tif") as src:
        z = src.read(1)
    assert set(np.unique(z)) == {0, 1, 2, 3}


def test_variogram_picture(field, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    from PIL import Image

    _samples, maps = field
    s = maps.surfaces["soil_resistance"]
    p = write_variogram_png(s, tmp_path / "vario.png")
    img = np.asarray(Image.open(p).convert("RGB"))
    assert img.shape == (480, 720, 3)
    blue = np.all(img == (33, 102, 172), axis=2).sum()
    red = np.all(img == (178, 24, 43), axis=2).sum()
    assert blue > 50  # the experimental points
    assert (red > 50) == (s.method == "ordinary-kriging")  # the model line, when kriged


def _node_reader(folder: Path) -> dict:  # type: ignore[type-arg]
    if shutil.which("node") is None:
        pytest.skip("node is not installed: the ISOXML export is read back with the isoxml npm package")
    if not (JS / "node_modules" / "isoxml").is_dir():
        pytest.skip(f"{JS}/node_modules is missing: `npm ci --prefix tests/js` (scripts/bootstrap runs it)")
    r = subprocess.run(["node", str(JS / "read_taskdata.mjs"), str(folder)], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout)  # type: ignore[no-any-return]


def test_isoxml_taskdata_reads_back_with_isoxml_js(field, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    samples, maps = field
    out = tmp_path / "TASKDATA"
    info = write_taskdata(samples, maps, out, field_name="North 7", period_s=1.0)
    assert sorted(p.name for p in out.iterdir()) == ["TASKDATA.XML", "TLG00001.BIN", "TLG00001.XML"]
    d = _node_reader(out)
    # isoxml looks the TLG files up in lower case and says so; ISO 11783-10 names them in upper case
    assert all("Letter case" in w for w in d["warnings"]), d["warnings"]
    assert d["version"] == ["4", "3"] and d["software"] == "tlog"
    assert d["partfields"][0]["designator"] == "North 7"
    task = d["tasks"][0]
    assert task["status"] == "4"
    assert task["proprietary"]["P0_tlog_exponent"] == f"{maps.exponent.exponent:.4f}"
    assert task["proprietary"]["P0_tlog_cleaning"] == maps.cleaning.describe()
    tl = task["timeLogs"][0]
    assert tl["parsingErrors"] == [] and tl["records"] == info["records"]
    assert tl["validPositions"] == info["records"]
    by_ddi = {v["ddi"]: v for v in tl["valuesInfo"]}
    assert set(by_ddi) == {141, 52, 397, 149, DRAUGHT_DDI}
    assert by_ddi[52]["unit"] == "mm" and by_ddi[397]["unit"] == "mm/s"
    assert by_ddi[DRAUGHT_DDI]["unit"] == "kN" and by_ddi[DRAUGHT_DDI]["scale"] == 0.001
    assert by_ddi[141]["min"] == 0 and by_ddi[141]["max"] == 1
    assert by_ddi[149]["min"] == by_ddi[149]["max"] == 6000
    # the first record, recomputed here from the samples
    t = np.asarray(samples.t_ns)
    first = tl["first"]
    when = dt.datetime.fromtimestamp(int(t[0]) // 1_000_000 / 1000, tz=dt.UTC)
    assert first["time"] == when.strftime("%Y-%m-%dT%H:%M:%S.") + f"{when.microsecond // 1000:03d}Z"
    lat, lon = from_utm(maps.tine_e_m[:1], maps.tine_n_m[:1], maps.epsg)
    assert first["position"]["PositionNorth"] == pytest.approx(float(lat[0]), abs=1.5e-7)
    assert first["position"]["PositionEast"] == pytest.approx(float(lon[0]), abs=1.5e-7)
    assert first["position"]["PositionStatus"] == "4"
    assert first["position"]["HDOP"] == pytest.approx(0.8) and first["position"]["NumberOfSatellites"] == 14
    v = first["values"]
    assert v["0034_DET-1"] == round(float(samples.depth_mm[0]))
    assert v["018D_DET-1"] == round(float(samples.speed_m_s[0]) * 1000)
    assert v[f"{DRAUGHT_DDI:04X}_DET-1"] == round(float(samples.draught_kn[0]) * 1000)
    # one record a second: the last is within a second of the last sample
    last = dt.datetime.fromisoformat(tl["last"]["time"].replace("Z", "+00:00"))
    assert abs(last.timestamp() - int(t[-1]) / 1e9) < 1.0
    deepest = round(float(np.max(np.asarray(samples.depth_mm)[:: int(len(samples) / info["records"])])))
    assert abs(by_ddi[52]["max"] - deepest) <= 30  # the same order: the depths, not garbage


def test_isoxml_leaves_unknown_values_out_of_a_record(field, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    samples, maps = field
    samples2 = type(samples)(**{k: (None if v is None else np.array(v, copy=True)) for k, v in vars(samples).items()})
    samples2.depth_mm[:200] = np.nan
    write_taskdata(samples2, maps, tmp_path / "T", period_s=1.0)
    d = _node_reader(tmp_path / "T")
    tl = d["tasks"][0]["timeLogs"][0]
    assert tl["parsingErrors"] == []
    assert "0034_DET-1" not in tl["first"]["values"] and "EF00_DET-1" in tl["first"]["values"]
    assert "0034_DET-1" in tl["last"]["values"]
