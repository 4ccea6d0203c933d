"""Undulation: elevation corrected for antenna height and tilt, the field's plane removed, axle roughness."""

from __future__ import annotations

import math

import numpy as np
import pytest

from processing.maps.undulation import detrended, fit_plane, ground_elevation_m, ground_point, roughness_by_group


def test_ground_elevation_takes_off_the_tilted_antenna() -> None:
    assert ground_elevation_m(98.1, 3.1) == pytest.approx(95.0)
    # 2 deg nose up and 1 deg right down: 3.1 cos2 cos1 = 3.09764 m
    z = ground_elevation_m(98.1, 3.1, 2.0, 1.0)
    assert z == pytest.approx(98.1 - 3.1 * math.cos(math.radians(2)) * math.cos(math.radians(1)), abs=1e-12)
    # an antenna 1 m ahead of the pitch centre rises by sin(pitch) x 1 m when the nose comes up
    assert ground_elevation_m(98.1, 3.1, 2.0, 0.0, 1.0) == pytest.approx(
        98.1 - 3.1 * math.cos(math.radians(2)) - math.sin(math.radians(2)), abs=1e-12
    )
    a = ground_elevation_m(np.array([98.1, 98.2]), 3.1, np.array([0.0, 0.0]))
    assert np.allclose(a, [95.0, 95.1])


def test_ground_point_under_a_leaning_mast() -> None:
    # heading north, nose up 1 deg: the mast leans back, the ground point is 3.1 sin(1 deg) ahead (north)
    e, n = ground_point(0.0, 0.0, 0.0, 3.1, 1.0, 0.0)
    assert (e, n) == pytest.approx((0.0, 3.1 * math.sin(math.radians(1.0))), abs=1e-12)
    # heading east, right side down 2 deg: the mast leans right (south), the ground point is north of it
    e, n = ground_point(0.0, 0.0, 90.0, 3.1, 0.0, 2.0)
    assert (e, n) == pytest.approx((0.0, 3.1 * math.sin(math.radians(2.0))), abs=1e-12)


def test_the_plane_is_the_slope_and_the_rest_is_micro_relief() -> None:
    rng = np.random.default_rng(0)
    e, n = rng.uniform(0, 200, 500), rng.uniform(0, 200, 500)
    bumps = 0.03 * np.sin(e / 7.0) * np.cos(n / 9.0)
    z = 90.0 + 0.008 * n - 0.003 * e + bumps
    p = fit_plane(e, n, z)
    assert p.slope_n == pytest.approx(0.008, abs=2e-4) and p.slope_e == pytest.approx(-0.003, abs=2e-4)
    assert p.slope_pct == pytest.approx(math.hypot(0.8, 0.3), abs=0.03)
    mr = detrended(e, n, z, p)
    assert np.corrcoef(mr, bumps)[0, 1] > 0.99


def test_a_plane_needs_three_points_not_on_a_line() -> None:
    with pytest.raises(ValueError, match="3 points"):
        fit_plane(np.array([0.0, 1.0]), np.array([0.0, 1.0]), np.array([0.0, 1.0]))
    with pytest.raises(ValueError, match="line"):
        fit_plane(np.arange(5.0), np.arange(5.0), np.arange(5.0))


def test_roughness_is_the_rms_about_the_trend() -> None:
    t = np.arange(0, 10, 0.001)
    g = (t // 5).astype(np.int64)  # two groups of 5 s
    amp = np.where(g == 0, 4.0, 1.0)
    fah = 940 + 3.0 * t + amp * np.sin(2 * np.pi * t / 0.25)  # a trend the RMS ignores
    rah = 704 + amp * np.sin(2 * np.pi * t / 0.2)
    r = roughness_by_group(g, t, fah, rah)
    assert r == pytest.approx([4 / math.sqrt(2), 1 / math.sqrt(2)], rel=0.01)
