"""Surfaces: tlog's local ordinary kriging against GSTools' own, a known
smooth field reproduced, the IDW fallback named, the worked-area mask."""

from __future__ import annotations

import gstools as gs
import numpy as np
import pytest

from processing.maps.surface import (
    IDW,
    ORDINARY_KRIGING,
    Grid,
    KrigeParams,
    fit_variogram,
    grid_for,
    interpolate,
    krige,
    worked_mask,
)


def _smooth(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    return 20.0 + 3.0 * np.sin(x / 15.0) + 2.0 * np.cos(y / 11.0)


def _cells(seed: int = 2, spacing: float = 3.3, step: float = 5.0, size: float = 100.0):  # type: ignore[no-untyped-def]
    x, y = np.meshgrid(np.arange(1.0, size, spacing), np.arange(2.5, size, step))
    x, y = x.ravel(), y.ravel()
    rng = np.random.default_rng(seed)
    return x, y, _smooth(x, y) + rng.normal(0, 0.3, x.size)


def test_local_kriging_equals_gstools_ordinary_kriging() -> None:
    rng = np.random.default_rng(4)
    x, y = rng.uniform(0, 60, 150), rng.uniform(0, 60, 150)
    z = _smooth(x, y) + rng.normal(0, 0.2, x.size)
    vg = fit_variogram(x, y, z)
    assert vg.usable, vg.reason
    g = Grid(0.0, 60.0, 3.0, 20, 20, 32630)
    mask = np.ones((20, 20), dtype=bool)
    # one neighbourhood holding all the data: the same system GSTools solves
    wide = KrigeParams(tile_m=300.0, min_margin_m=300.0, max_margin_m=300.0)
    est, var = krige(x, y, z, g, vg, mask, wide)
    model = {"spherical": gs.Spherical, "exponential": gs.Exponential}[vg.model](
        dim=2, var=vg.partial_sill, len_scale=vg.len_scale_m, nugget=vg.nugget
    )
    ok = gs.krige.Ordinary(model, (x, y), z, exact=False, cond_err="nugget")
    gx, gy = g.centres()
    f, v = ok((gx.ravel(), gy.ravel()), mesh_type="unstructured", return_var=True)
    assert np.allclose(est.ravel(), f, atol=1e-6)
    assert np.allclose(var.ravel(), v, atol=1e-6)


def test_kriging_reproduces_a_smooth_field_better_than_a_constant() -> None:
    x, y, z = _cells()
    grid = grid_for(x, y, 32630, 2.0)
    mask = worked_mask(x, y, grid, 5.0)
    s = interpolate("test", "u", x, y, z, grid, mask)
    assert s.method == ORDINARY_KRIGING
    gx, gy = grid.centres()
    truth = _smooth(gx, gy)
    inner = mask & (gx > 5) & (gx < 95) & (gy > 5) & (gy < 95)
    rmse = float(np.sqrt(np.mean((s.values[inner] - truth[inner]) ** 2)))
    constant = float(np.std(truth[inner]))
    assert rmse < 0.2 * constant
    idw = interpolate("test", "u", x, y, z, grid, mask, method="idw")
    assert idw.method == IDW and idw.variogram.reason == "IDW asked for"
    # the standard error is honest: the truth lies within 3 of them of the surface nearly everywhere
    within = np.abs(s.values[inner] - truth[inner]) <= 3 * s.stderr[inner]
    assert within.mean() > 0.95
    assert float(np.nanmedian(s.stderr[inner])) < 0.5 * constant
    assert "spherical" in s.describe() or "exponential" in s.describe()


def test_the_standard_error_grows_in_a_gap() -> None:
    x, y, z = _cells()
    keep = ~((x > 40) & (x < 60) & (y > 40) & (y < 60))
    x, y, z = x[keep], y[keep], z[keep]
    grid = grid_for(x, y, 32630, 2.0)
    mask = np.ones((grid.ny, grid.nx), dtype=bool)
    s = interpolate("test", "u", x, y, z, grid, mask)
    gx, gy = grid.centres()
    centre = (np.abs(gx - 50) < 2) & (np.abs(gy - 50) < 2)
    near = (np.abs(gx - 30) < 2) & (np.abs(gy - 30) < 2)
    assert float(np.mean(s.stderr[centre])) > 2 * float(np.mean(s.stderr[near]))


def test_noise_has_no_variogram_and_falls_back_to_idw_by_name() -> None:
    rng = np.random.default_rng(7)
    x, y = rng.uniform(0, 100, 400), rng.uniform(0, 100, 400)
    z = rng.normal(0, 1, 400)
    grid = grid_for(x, y, 32630, 2.0)
    s = interpolate("noise", "u", x, y, z, grid, worked_mask(x, y, grid, 5.0))
    assert s.method == IDW
    assert s.variogram.reason != "fitted"
    assert "IDW" in s.describe() and "no error model" in s.stderr_kind


def test_too_few_points_fall_back_to_idw() -> None:
    x, y = np.array([0.0, 10.0, 20.0]), np.array([0.0, 5.0, 0.0])
    grid = grid_for(x, y, 32630, 2.0)
    s = interpolate("few", "u", x, y, np.array([1.0, 2.0, 3.0]), grid, worked_mask(x, y, grid, 5.0))
    assert s.method == IDW and "points" in s.variogram.reason
    assert np.nanmin(s.values) >= 1.0 and np.nanmax(s.values) <= 3.0


def test_the_grid_is_aligned_and_the_mask_is_the_worked_area() -> None:
    x, y = np.array([500001.3, 500050.0]), np.array([5700003.0, 5700004.0])
    g = grid_for(x, y, 32630, 2.0, pad_m=4.0)
    assert g.x0_m % 2.0 == 0 and g.y0_m % 2.0 == 0 and g.cell_m == 2.0
    gx, gy = g.centres()
    assert gx[0, 1] - gx[0, 0] == 2.0 and gy[0, 0] - gy[1, 0] == 2.0  # row 0 north
    m = worked_mask(x, y, g, 3.0)
    assert m.any() and not m.all()
    assert pytest.approx(g.area_ha_per_node) == 4e-4
