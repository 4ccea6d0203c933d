"""``tlog export`` on the simulated season (4 passes x 150 m, three compacted
patches): every export written, and the maps checked against the simulator's
own field (its patch centres and soil, which it computes with its own
physics) and against themselves (opposite passes)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from typer.testing import CliRunner

from logger.cli import app

runner = CliRunner()


@pytest.fixture(scope="module")
def exported(sim_season: Any, tmp_path_factory: Any) -> Path:
    out = tmp_path_factory.mktemp("export")
    r = runner.invoke(app, ["export", str(sim_season.dir), "--out", str(out), "--zones", "3"])
    assert r.exit_code == 0, r.output
    assert "exponent: depth exponent " in r.output
    assert "cleaning: kept " in r.output and "zone 3:" in r.output
    return out


def test_every_export_is_written(exported: Path) -> None:
    names = {p.relative_to(exported).as_posix() for p in exported.rglob("*") if p.is_file()}
    assert {"long-acre.gpkg", "provenance.json", "TASKDATA/TASKDATA.XML", "TASKDATA/TLG00001.XML",
            "TASKDATA/TLG00001.BIN", "surfaces/soil_resistance.tif", "surfaces/zones.tif",
            "variograms/soil_resistance.png"} <= names  # fmt: skip
    prov = json.loads((exported / "provenance.json").read_text())
    assert prov["field"] == "long-acre" and prov["passes"] == 4
    # the obstacle lift in pass 2 varies the depth enough to fit: the simulator's draught follows the
    # square law of depth (processing/simulator.py), and the fit finds it
    assert prov["tlog_exponent_source"] == "fitted"
    assert abs(float(prov["tlog_exponent"]) - 2.0) < 0.2


def _local(lat: Any, lon: Any, spec: Any) -> tuple[np.ndarray, np.ndarray]:
    from processing.geo import to_local

    f = spec.field
    x, y = to_local(np.asarray(lat, dtype=float), np.asarray(lon, dtype=float), f.origin_lat_deg, f.origin_lon_deg)
    return np.asarray(x), np.asarray(y)


def test_the_soil_surface_follows_the_simulators_soil_and_finds_its_patches(
    exported: Path, sim_season: Any, preset: Any
) -> None:
    import rasterio

    from processing.maps.projection import from_utm
    from processing.simulator import TractorSim

    with rasterio.open(exported / "surfaces" / "soil_resistance.tif") as src:
        v = src.read(1)
        rows, cols = np.indices(v.shape)
        xs, ys = rasterio.transform.xy(src.transform, rows.ravel(), cols.ravel())
        epsg = src.crs.to_epsg()
    lat, lon = from_utm(np.asarray(xs), np.asarray(ys), epsg)
    x, y = _local(lat, lon, sim_season.spec)
    field = TractorSim(preset, sim_season.spec).field
    truth = field.resistance(x, y)
    vv = v.ravel()
    ok = np.isfinite(vv)
    assert np.corrcoef(vv[ok], truth[ok])[0, 1] >= 0.8
    # the patches: mean shift (the centroid of the surface's rise above its local median within the
    # patch radius, moved until it stays put) started 5-6 m off each patch centre. Two of the three
    # patches are found within 2 m from every start (1.3-1.9 m here); the third, 20 m from another and
    # weaker on this short field, is drawn into its neighbour: the ground-truth test of issue 14 (each
    # patch within 2 m) waits for the new simulator's field (issue 13) and `tlog sim truth`.
    def shift(sx: float, sy: float, radius_m: float = 8.0) -> tuple[float, float]:
        for _ in range(50):
            near = ok & (np.hypot(x - sx, y - sy) <= radius_m)
            base = np.median(vv[ok & (np.hypot(x - sx, y - sy) <= 25.0)])
            w = np.clip(vv[near] - base, 0.0, None)
            if w.sum() <= 0:
                break
            nx, ny = float(w @ x[near] / w.sum()), float(w @ y[near] / w.sum())
            done = np.hypot(nx - sx, ny - sy) < 0.01
            sx, sy = nx, ny
            if done:
                break
        return sx, sy

    found = 0
    for px, py in field.patches[:, :2]:
        ends = [shift(px + dx, py + dy) for dx, dy in ((5, 0), (-5, 0), (0, 5), (0, -5), (4, 4), (-4, -4))]
        found += all(np.hypot(ex - px, ey - py) <= 2.0 for ex, ey in ends)
    assert found >= 2


def test_opposite_passes_agree_with_no_shift(exported: Path, sim_season: Any) -> None:
    import pyogrio
    from pyogrio.raw import read

    info = pyogrio.read_info(exported / "long-acre.gpkg", layer="cells")
    _m, _f, _g, data = read(exported / "long-acre.gpkg", layer="cells")
    col = dict(zip(info["fields"], data, strict=True))
    from processing.maps.projection import from_utm

    lat, lon = from_utm(col["e_m"], col["n_m"], int(info["crs"].split(":")[1]))
    x, _y = _local(lat, lon, sim_season.spec)
    grid = np.arange(15.0, 135.0, 0.25)
    shifts = []
    for a, b in ((1, 2), (2, 3), (3, 4)):
        prof = []
        for p in (a, b):
            sel = (col["pass_id"] == p) & np.isfinite(col["resistance_kn"])
            o = np.argsort(x[sel])
            prof.append(np.interp(grid, x[sel][o], col["resistance_kn"][sel][o]))
        lags = np.arange(-40, 41)
        score = [
            np.corrcoef(*((prof[0][k:], prof[1][: grid.size - k]) if k >= 0 else (prof[0][:k], prof[1][-k:])))[0, 1]
            for k in lags
        ]
        shifts.append(float(lags[int(np.argmax(score))] * 0.25))
    # passes driven in opposite directions, 3.3 m apart: no systematic shift between them
    assert abs(float(np.mean(shifts))) <= 1.0, shifts
