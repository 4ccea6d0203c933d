"""processing.fields (a track's share inside a boundary, seasons) and processing.maps.seasons' own
variogram fit, checked against GSTools' (surface.fit_variogram) on the same points."""

from __future__ import annotations

import math

import numpy as np
import pytest

from processing import fields as pf


def _square_wkt(lat0: float, lon0: float, side_m: float) -> str:
    dlat = side_m / 111_195.0
    dlon = side_m / (111_195.0 * math.cos(math.radians(lat0)))
    pts = [(lon0, lat0), (lon0 + dlon, lat0), (lon0 + dlon, lat0 + dlat), (lon0, lat0 + dlat), (lon0, lat0)]
    return "POLYGON((" + ",".join(f"{a} {b}" for a, b in pts) + "))"


def test_a_tracks_share_decides_its_field() -> None:
    """A 100 m square: a line 60 % inside it is placed there, one 40 % inside is outside every boundary
    (its share said); the area is the square's."""
    lat0, lon0 = 52.0, -0.6
    b = pf.Boundary.from_wkt(7, _square_wkt(lat0, lon0, 100.0))
    assert pf.area_ha(_square_wkt(lat0, lon0, 100.0)) == pytest.approx(1.0, rel=0.002)
    per_m = 1.0 / (111_195.0 * math.cos(math.radians(lat0)))
    lat = np.full(2, lat0 + 50.0 / 111_195.0)
    for inside_m, placed in ((60.0, 7), (40.0, None)):
        lon = np.array([lon0 + (100.0 - inside_m) * per_m, lon0 + (200.0 - inside_m) * per_m])
        fid, share = pf.assign([b], lat, lon)
        assert fid == placed and share == pytest.approx(inside_m / 100.0, abs=0.005)


def test_seasons_follow_the_campaign_start() -> None:
    cal, aug = pf.SeasonRule(), pf.SeasonRule.parse("08-01")
    t = int(np.datetime64("2027-03-15T00:00:00", "ns").astype(np.int64))
    assert cal.season(t) == 2027 and aug.season(t) == 2026
    a, b = aug.bounds_ns(2026)
    assert a <= t < b and aug.season(a) == 2026 and aug.season(b) == 2027 and aug.season(a - 1) == 2025
    with pytest.raises(pf.BoundaryError):
        pf.SeasonRule.parse("02-30")


def test_the_fast_variogram_fit_agrees_with_gstools() -> None:
    """A smooth field sampled at 2,000 points plus noise: the SciPy fit and GSTools' fit of the same
    experimental variogram agree on the sill (to 15 %) and both are usable (seeds 0-2, none tuned on)."""
    from processing.maps.seasons import fit_variogram_fast
    from processing.maps.surface import fit_variogram

    for seed in range(3):
        rng = np.random.default_rng(seed)
        x, y = rng.uniform(0, 300, 2000), rng.uniform(0, 200, 2000)
        k = rng.uniform(0.02, 0.08, (8, 2))
        ph = rng.uniform(0, 2 * np.pi, 8)
        v = 40 + 3 * np.sin(np.outer(x, k[:, 0]) + np.outer(y, k[:, 1]) + ph).sum(axis=1) + rng.normal(0, 1, x.size)
        fast, ref = fit_variogram_fast(x, y, v, seed=seed), fit_variogram(x, y, v, seed=seed)
        assert fast.usable and ref.usable, (fast.reason, ref.reason)
        sill_f, sill_r = fast.nugget + fast.partial_sill, ref.nugget + ref.partial_sill
        assert sill_f == pytest.approx(sill_r, rel=0.15), (fast.describe(), ref.describe())


def test_a_season_difference_on_idw_colours_nothing() -> None:
    """Too few cells to fit a variogram: both seasons fall back to IDW, whose neighbours' spread is no
    estimation error, so a large difference is shown but never called significant; the same field with
    enough cells is kriged and the change is significant."""
    from processing.maps.seasons import season_difference
    from processing.maps.surface import IDW, ORDINARY_KRIGING

    rng = np.random.default_rng(1)

    def cells(n: int, gain: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        x, y = rng.uniform(0, 100, n), rng.uniform(0, 60, n)
        return x, y, 40.0 + 3.0 * np.sin(x / 15.0) + gain * (np.hypot(x - 50, y - 30) < 15) + rng.normal(0, 0.5, n)

    # six cells in the changed disc, the same places both seasons
    fx, fy = 50.0 + np.array([-6.0, -3.0, 0.0, 3.0, 6.0, 0.0]), 30.0 + np.array([0.0, 3.0, -3.0, 3.0, 0.0, 6.0])
    few = season_difference((fx, fy, np.full(6, 40.0)), (fx, fy, np.full(6, 60.0)), 27700, "soil resistance", "kN")
    assert IDW in (few.a.method, few.b.method)
    assert np.nanmax(np.abs(few.difference)) > 5.0 and not few.significant.any()
    many = season_difference(cells(600, 0.0), cells(600, 20.0), 27700, "soil resistance", "kN")
    assert many.a.method == many.b.method == ORDINARY_KRIGING
    assert many.significant.any()
