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

#: a long file: the test command starts it first (tests/conftest.py)
pytestmark = pytest.mark.slow

runner = CliRunner()


@pytest.fixture(scope="module")
def exported(sim_season: Any, tmp_path_factory: Any) -> Path:
    out = tmp_path_factory.mktemp("export")
    r = runner.invoke(app, ["export", str(sim_season.dir), "--out", str(out), "--zones", "3"])
    assert r.exit_code == 0, r.output
    assert "exponent: depth exponent " in r.output
    assert "cleaning: kept " in r.output and "zone 3:" in r.output
    return out


def test_every_export_is_written(exported: Path, sim_season: Any) -> None:
    names = {p.relative_to(exported).as_posix() for p in exported.rglob("*") if p.is_file()}
    assert {"long-acre.gpkg", "provenance.json", "TASKDATA/TASKDATA.XML", "TASKDATA/TLG00001.XML",
            "TASKDATA/TLG00001.BIN", "surfaces/soil_resistance.tif", "surfaces/zones.tif",
            "variograms/soil_resistance.png"} <= names  # fmt: skip
    prov = json.loads((exported / "provenance.json").read_text())
    assert prov["field"] == "long-acre" and prov["passes"] == 4
    # the simulated soil has a depth law of its own (processing/simulator: SoilSpec.depth_exponent);
    # the exponent the maps use, fitted or the study's, is within 0.15 of it
    print(prov["tlog_exponent_label"])
    assert abs(float(prov["tlog_exponent"]) - sim_season.spec.soil.depth_exponent) <= 0.15


def _local(lat: Any, lon: Any, spec: Any) -> tuple[np.ndarray, np.ndarray]:
    from processing.geo import to_local

    f = spec.field
    x, y = to_local(np.asarray(lat, dtype=float), np.asarray(lon, dtype=float), f.origin_lat_deg, f.origin_lon_deg)
    return np.asarray(x), np.asarray(y)


@pytest.fixture(scope="module")
def truth(sim_season: Any, tmp_path_factory: Any) -> dict[str, Any]:
    """`tlog sim truth` of the season's field (its seed, size and the patches the fixture gave it)."""
    sp = sim_season.spec
    args = ["--seed", str(sp.seed), "--passes", str(sp.field.passes), "--length", str(sp.field.length_m),
            "--patches-per-ha", str(sp.soil.patches_per_ha), "--patch-gain", str(sp.soil.patch_gain),
            "--field-variation", sp.field.variation]  # fmt: skip
    out = tmp_path_factory.mktemp("truth") / "truth.geojson"
    r = runner.invoke(app, ["sim", "truth", "--out", str(out), *args])
    assert r.exit_code == 0, r.output
    return json.loads(out.read_text())  # type: ignore[no-any-return]


def test_sim_truth_is_the_simulators_field(truth: dict[str, Any], sim_season: Any) -> None:
    feats = truth["features"]
    patches = [f for f in feats if f["properties"]["kind"] == "patch"]
    grid = [f for f in feats if f["properties"]["kind"] == "grid"]
    assert len(patches) == 3 and all(f["properties"]["radius_m"] == 8.0 for f in patches)
    assert all(0.2 < f["properties"]["gain"] < 0.4 for f in patches)
    # a 2 m grid over the 150 m x 13.2 m field: soil resistance at the reference depth and work speed
    assert len(grid) == 76 * 7
    k = np.array([f["properties"]["soil_resistance_kn"] for f in grid])
    assert 30.0 < k.mean() < 45.0 and k.max() > 1.2 * k.min()
    z = np.array([f["properties"]["elevation_m"] for f in grid])
    assert 94.0 < z.min() < z.max() < 97.5
    assert truth["tlog"]["depth_exponent"] == sim_season.spec.soil.depth_exponent


# The patches are found on tlog's surface at the truth's own 2 m grid points, by the same fit as on the
# truth, and compared with both. Fitted to every pixel of the exported raster instead (the xfail until
# issue 26), the joint fit is ill-conditioned: patches 1 and 2 lie 20 m apart along the same pass at the
# strip's edge, and a patch's width trades against the cubic background, so it landed 3.2 m off (size
# 9.6 m) from one start and 7.2 m off (size 14) from another, and 7.0-7.5 m off (size 15) on the pixels
# inside the field alone. On the grid points, from every start (seed 5, not tuned on), against the
# simulator's centres: 1.35, 1.98 and 1.57 m (patch 2: 1.49 along, 1.31 across, where the passes are 3.3 m
# apart). The same fit on the truth's own grid is 1.83, 0.78 and 0.94 m off them (the random soil around
# a patch of 8 m moves its crest), and the map's fit is 0.70, 1.26 and 0.92 m from the truth's fit: the
# fit and the map share the error.
# The sizes are held to the truth's own fit (its random soil widens patch 2 to 9.95 m), not to the
# simulator's 8 m, which the truth's grid does not show either.
@pytest.mark.parametrize("part", ["surface", "patches"])
def test_the_soil_surface_follows_the_truth_and_finds_its_patches(part: str, exported: Path, truth: dict[str, Any],
                                                                  sim_season: Any) -> None:  # fmt: skip
    import rasterio

    from processing.maps.projection import to_utm

    grid = [f for f in truth["features"] if f["properties"]["kind"] == "grid"]
    glon = np.array([f["geometry"]["coordinates"][0] for f in grid])
    glat = np.array([f["geometry"]["coordinates"][1] for f in grid])
    gk = np.array([f["properties"]["soil_resistance_kn"] for f in grid])
    with rasterio.open(exported / "surfaces" / "soil_resistance.tif") as src:
        v = src.read(1)
        epsg = src.crs.to_epsg()
        e, n = to_utm(glat, glon, epsg)
        rows, cols = rasterio.transform.rowcol(src.transform, e, n)
        rows, cols = np.asarray(rows), np.asarray(cols)
        inside = (rows >= 0) & (rows < v.shape[0]) & (cols >= 0) & (cols < v.shape[1])
        at = np.full(gk.size, np.nan)
        at[inside] = v[rows[inside], cols[inside]]
    ok = np.isfinite(at)
    assert ok.sum() > 0.8 * gk.size  # the worked area covers the field
    r = float(np.corrcoef(at[ok], gk[ok])[0, 1])
    assert r >= 0.8, r
    if part == "surface":
        return
    # the patches: the surface fitted as a smooth background (cubic along the passes, linear across)
    # plus one Gaussian rise per patch, each started 5-6 m off its centre; a joint fit, since two of the
    # patches lie 20 m apart and every patch reaches past the 13 m worked strip
    from scipy.optimize import least_squares

    gx, gy = _local(glat, glon, sim_season.spec)
    centres = [
        _local(f["geometry"]["coordinates"][1], f["geometry"]["coordinates"][0], sim_season.spec)
        for f in truth["features"]
        if f["properties"]["kind"] == "patch"
    ]

    def fit_patches(px_: np.ndarray, py_: np.ndarray, pv: np.ndarray, dx: float, dy: float) -> np.ndarray:
        u, w = (px_ - px_.mean()) / 75.0, (py_ - py_.mean()) / 10.0

        def model(p: np.ndarray) -> np.ndarray:
            out = p[0] + p[1] * u + p[2] * u**2 + p[3] * u**3 + p[4] * w + p[5] * u * w
            for cx, cy, a, s in p[6:].reshape(-1, 4):
                out = out + a * np.exp(-((px_ - cx) ** 2 + (py_ - cy) ** 2) / (2 * s * s))
            return out

        p0, lo, hi = [float(np.median(pv)), 0, 0, 0, 0, 0], [-np.inf] * 6, [np.inf] * 6
        for px, py in centres:
            p0 += [float(px) + dx, float(py) + dy, 3.0, 6.0]
            lo += [float(px) + dx - 12, float(py) + dy - 12, 0.0, 2.0]
            hi += [float(px) + dx + 12, float(py) + dy + 12, np.inf, 20.0]
        return least_squares(lambda p: model(p) - pv, p0, bounds=(lo, hi)).x[6:].reshape(-1, 4)  # type: ignore[no-any-return]

    for dx, dy in ((5.0, 0.0), (-4.0, -4.0), (0.0, 5.0)):
        fit = fit_patches(gx[ok], gy[ok], at[ok], dx, dy)
        own = fit_patches(gx, gy, gk, dx, dy)  # the truth's own patches, by the same fit
        off = np.array([(cx - px, cy - py) for (cx, cy, _a, _s), (px, py) in zip(fit, centres, strict=True)])
        # every patch centre within the target's 2 m of the simulator's own, in two dimensions
        assert np.all(np.hypot(off[:, 0], off[:, 1]) <= 2.0), (dx, dy, off)
        # the map's own share: within 1.5 m of where the same fit puts the truth's patches (that fit is itself
        # up to 1.8 m off the simulator's centres: its random soil moves a patch's crest)
        assert np.all(np.hypot(*(fit[:, :2] - own[:, :2]).T) <= 1.5), (fit[:, :2], own[:, :2])
        assert np.all(np.abs(fit[:, 3] - own[:, 3]) <= 1.5), (fit[:, 3], own[:, 3])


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


def test_who_set_the_depth_is_read_from_the_recording_or_given(tmp_path: Path) -> None:
    import dataclasses

    from logger.agronomy.export import control_of
    from processing.config import load_preset

    cfg = load_preset("mf8480")
    assert control_of({"sim_hitch": "position"}, cfg)[0] == "position"
    assert control_of({}, cfg) == ("tlog", "tlog's controller was enabled (the recording's configuration)")
    off = dataclasses.replace(cfg, control=dataclasses.replace(cfg.control, enabled=False))
    assert control_of({}, off)[0] == "draught" and "assumed" in control_of({}, off)[1]
    r = runner.invoke(app, ["export", str(tmp_path), "--out", str(tmp_path / "o"), "--control", "guessed"])
    assert r.exit_code == 2 and "guessed" in r.output and "--control" in r.output
