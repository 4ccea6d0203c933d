"""A field's maps on the page and as downloads: the surfaces, micro-relief and
zones of processing.maps, made by the server from the field's recordings
(the simulated season: 4 passes of 150 m recorded through the recorder),
served as GeoJSON squares of the field's grid, and tlog export's files. The
squares are checked against the GeoTIFF the export writes (its own
geotransform, through rasterio): each square's value is the raster's at its
centre."""

from __future__ import annotations

import io
import zipfile
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

API = "/api/v1"


@pytest.fixture(scope="module")
def maps_client(sim_season: SimpleNamespace, tmp_path_factory: pytest.TempPathFactory) -> Any:
    from starlette.testclient import TestClient

    from logger.agronomy.web.app import ServeOptions, create_app

    app = create_app(ServeOptions(db=str(sim_season.db), recordings=sim_season.dir))
    with TestClient(app) as c:
        fid = next(f["id"] for f in c.get(f"{API}/fields").json() if f["name"] == "long-acre")
        tifs = tmp_path_factory.mktemp("tifs")
        r = c.get(f"{API}/exports/geotiff", params={"field_id": fid})
        assert r.status_code == 200, r.text
        with zipfile.ZipFile(io.BytesIO(r.content)) as z:
            z.extractall(tifs)
        yield SimpleNamespace(c=c, fid=fid, tifs=tifs / "surfaces")


def _squares_against_tif(fc: dict[str, Any], tif: Path) -> int:
    import rasterio

    from processing.maps.projection import to_utm

    n = 0
    with rasterio.open(tif) as ds:
        assert ds.crs.to_epsg() == fc["epsg"] and abs(ds.transform.a) == pytest.approx(fc["grid_m"])
        band = ds.read(1)
        for f in fc["features"]:
            ring = np.array(f["geometry"]["coordinates"][0])
            e, nn = to_utm(ring[:, 1], ring[:, 0], fc["epsg"])
            # a square of the grid: grid_m a side, counter-clockwise
            assert np.hypot(np.diff(e), np.diff(nn)) == pytest.approx([fc["grid_m"]] * 4, abs=0.01)
            assert 0.5 * np.sum(e[:-1] * nn[1:] - e[1:] * nn[:-1]) > 0
            t = ds.transform  # the raster's own geotransform (north-up)
            col = int((float(e[:4].mean()) - t.c) // t.a)
            row = int((float(nn[:4].mean()) - t.f) // t.e)
            assert band[row, col] == pytest.approx(f["properties"]["value"], abs=1e-3)
            n += 1
        assert n == int(np.isfinite(band).sum()) if band.dtype.kind == "f" else True
    return n


def test_a_surface_is_the_grid_squares_of_the_fields_map(maps_client: Any) -> None:
    c, fid = maps_client.c, maps_client.fid
    info = {x["name"]: x for x in c.get(f"{API}/fields/{fid}").json()["layers"]}
    assert info["micro-relief"]["surface_available"] and info["zones"]["surface_available"]
    for layer, name in (("soil-resistance", "soil_resistance"), ("micro-relief", "micro_relief"),
                        ("altitude", "relative_elevation")):  # fmt: skip
        r = c.get(f"{API}/fields/{fid}/surfaces/{layer}")
        assert r.status_code == 200 and r.headers["content-type"].startswith("application/geo+json")
        fc = r.json()
        assert fc["kind"] == "surface" and fc["surface"] == name and fc["count"] > 50
        assert "kriging" in fc["method"].lower() or "idw" in fc["method"].lower()
        assert fc["provenance"]["tlog_exponent"] and fc["files"]
        assert all(f["properties"]["stderr"] is None or f["properties"]["stderr"] >= 0 for f in fc["features"])
        assert _squares_against_tif(fc, maps_client.tifs / f"{name}.tif") == fc["count"]


def test_the_zones_are_the_zones_raster(maps_client: Any) -> None:
    z = maps_client.c.get(f"{API}/fields/{maps_client.fid}/surfaces/zones").json()
    k = len(z["zones"])
    assert z["kind"] == "zones" and k >= 2 and z["range"] == [1.0, float(k)]
    labels = [f["properties"]["value"] for f in z["features"]]
    assert set(labels) == set(range(1, k + 1))
    for st in z["zones"]:  # each zone's area is its squares'
        assert st["area_ha"] == pytest.approx(labels.count(st["zone"]) * z["grid_m"] ** 2 / 10_000)
    _squares_against_tif(z, maps_client.tifs / "zones.tif")


def test_the_fields_maps_download_as_tlog_export_writes_them(maps_client: Any, tmp_path: Path) -> None:
    import pyogrio
    from PIL import Image

    c, fid = maps_client.c, maps_client.fid
    r = c.get(f"{API}/exports/gpkg", params={"field_id": fid})
    assert r.status_code == 200 and "attachment" in r.headers["content-disposition"]
    (tmp_path / "m.gpkg").write_bytes(r.content)
    layers = dict(pyogrio.list_layers(tmp_path / "m.gpkg").tolist())
    assert {"cells", "surface_points", "zones"} <= set(layers)
    assert pyogrio.read_info(tmp_path / "m.gpkg", layer="surface_points")["features"] > 50
    for kind, inside in (("isoxml", "TASKDATA/"), ("variograms", "variograms/")):
        r = c.get(f"{API}/exports/{kind}", params={"field_id": fid})
        assert r.status_code == 200 and r.headers["content-type"] == "application/zip", kind
        with zipfile.ZipFile(io.BytesIO(r.content)) as z:
            names = z.namelist()
            assert names and all(n.startswith(inside) for n in names), names
            z.extractall(tmp_path / kind)
    assert "TLG00001" in (tmp_path / "isoxml" / "TASKDATA" / "TASKDATA.XML").read_text()
    png = next((tmp_path / "variograms" / "variograms").glob("*.png"))
    assert Image.open(png).size[0] > 100
