"""The whole pipeline on a synthetic field whose soil, depth law and lever
arm are known (tests/conftest.py: make_synth_field): cells at the tine, the
exponent fitted, cleaning counted, confidence, surfaces against the truth."""

from __future__ import annotations

import numpy as np
import pytest

from processing.geo import to_local
from processing.maps import MapInputError, MapParams, map_field
from processing.maps.projection import from_utm


@pytest.fixture(scope="module")
def field(synth_field):  # type: ignore[no-untyped-def]
    samples, truth = synth_field()
    return samples, truth, map_field(samples)


def _local(maps, e, n, truth):  # type: ignore[no-untyped-def]
    lat, lon = from_utm(np.asarray(e, dtype=float), np.asarray(n, dtype=float), maps.epsg)
    return to_local(lat, lon, *truth["origin"])


def _shift_m(maps, truth, a: int, b: int) -> float:  # type: ignore[no-untyped-def]
    """The along-track lag (m) best aligning two passes' cell profiles of the index."""
    c = maps.cells
    _x, y = _local(maps, c["e_m"], c["n_m"], truth)
    grid = np.arange(20.0, 100.0, 0.25)
    prof = []
    for p in (a, b):
        sel = (c["pass_id"] == p) & np.isfinite(c["resistance_kn"])
        o = np.argsort(y[sel])
        prof.append(np.interp(grid, y[sel][o], c["resistance_kn"][sel][o]))
    lags = np.arange(-40, 41)  # x 0.25 m
    score = []
    for k in lags:
        u, v = (prof[0][k:], prof[1][: len(grid) - k]) if k >= 0 else (prof[0][:k], prof[1][-k:])
        score.append(np.corrcoef(u, v)[0, 1])
    return float(lags[int(np.argmax(score))] * 0.25)


def test_opposite_passes_agree_at_the_tine_and_not_at_the_antenna(field, synth_field) -> None:  # type: ignore[no-untyped-def]
    samples, truth, maps = field
    assert abs(_shift_m(maps, truth, 3, 4)) <= 1.0
    at_antenna = map_field(samples, MapParams(tine_behind_m=0.0), surfaces=False)
    assert abs(abs(_shift_m(at_antenna, truth, 3, 4)) - 5.6) <= 1.0


def test_the_exponent_is_fitted_to_the_field(field, cone_index_draught) -> None:  # type: ignore[no-untyped-def]
    samples, _truth, maps = field
    fit = maps.exponent
    assert fit.source == "fitted"
    kept = maps.sample_code == 0
    d = np.asarray(samples.depth_mm)[kept]
    truth = np.polyfit(np.log(d), np.log(cone_index_draught(d)), 1)[0]
    assert fit.exponent == pytest.approx(truth, abs=0.1)


def test_a_field_at_one_depth_uses_the_studys_exponent(synth_field) -> None:  # type: ignore[no-untyped-def]
    samples, _truth = synth_field(passes=4, depths_mm=(400.0,))
    maps = map_field(samples, MapParams(control="mixed"), surfaces=False)
    assert maps.exponent.source == "study-mixed-control" and maps.exponent.exponent == 2.66
    assert "study's value" in maps.provenance()["tlog_exponent_label"]


def test_cleaning_is_counted_by_reason(field) -> None:  # type: ignore[no-untyped-def]
    samples, _truth, maps = field
    c = maps.cleaning.counts
    assert c["not_in_pass"] == 8 * 40  # the headland turns
    assert c["fault"] == 60  # the injected fault
    assert c["edge"] > 0 and c["kept"] > 0.8 * (len(samples) - 320)
    assert sum(c.values()) == len(samples)
    assert "fault 60" in maps.provenance()["tlog_cleaning"]


def test_cells_carry_their_confidence(field) -> None:  # type: ignore[no-untyped-def]
    _samples, _truth, maps = field
    c = maps.cells
    assert set(c["depth_source"][c["pass_id"] == 1]) <= {"predicted", "none"}
    assert (c["depth_source"][c["pass_id"] == 0] == "depth-wheel").sum() > 10
    faulty = c["faults_seen"] > 0
    assert faulty.any() and not (c["confidence"][faulty] == "high").any()
    assert (c["rtk_share"][c["pass_id"] == 3] < 1).any()
    assert (c["fix"][c["pass_id"] == 0] == "rtk-fixed").all()
    assert (c["confidence"] == "high").sum() > len(c["confidence"]) / 2
    assert np.all(c["kept"] <= c["samples"])
    ok = np.isfinite(c["resistance_kn"])
    assert np.allclose(c["resistance_kpa"][ok], c["resistance_kn"][ok] / (3.3 * 0.4))


def test_the_soil_surface_finds_the_patch_and_follows_the_truth(field) -> None:  # type: ignore[no-untyped-def]
    _samples, truth, maps = field
    s = maps.surfaces["soil_resistance"]
    gx, gy = maps.grid.centres()
    x, y = _local(maps, gx.ravel(), gy.ravel(), truth)
    x, y = x.reshape(gx.shape), y.reshape(gy.shape)
    px, py, sig, gain = truth["patch"]
    soil = 1.0 + 0.12 * np.sin(2 * np.pi * x / 50.0) * np.cos(2 * np.pi * y / 70.0)
    soil += gain * np.exp(-((x - px) ** 2 + (y - py) ** 2) / (2 * sig**2))
    ok = np.isfinite(s.values)
    assert np.corrcoef(s.values[ok], soil[ok])[0, 1] >= 0.8
    near = ok & (np.hypot(x - px, y - py) < 15.0)
    k = np.argmax(np.where(near, s.values, -np.inf))
    assert np.hypot(x.ravel()[k] - px, y.ravel()[k] - py) <= 2.0


def test_undulation_and_zones(field) -> None:  # type: ignore[no-untyped-def]
    _samples, _truth, maps = field
    assert maps.plane is not None and maps.plane.slope_pct == pytest.approx(0.8, abs=0.05)
    for name in ("soil_resistance", "depth", "relative_elevation", "micro_relief", "roughness"):
        assert name in maps.surfaces, name
        assert f"tlog_method_{name}" in maps.provenance()
    # the rough strip west of x = 8 m: 6 mm amplitude, 1 mm elsewhere
    r = maps.cells["roughness_mm"]
    assert np.nanmax(r) > 3.0 and np.nanmin(r) < 1.5
    assert maps.zones is not None and len(maps.zones.stats) == 3
    assert sum(z.nodes for z in maps.zones.stats) == int((maps.zones.labels > 0).sum())


def test_samples_without_positions_are_refused(synth_field) -> None:  # type: ignore[no-untyped-def]
    samples, _truth = synth_field(passes=2)
    samples.lat_deg = np.full(len(samples), np.nan)
    with pytest.raises(MapInputError, match="GNSS position"):
        map_field(samples)
