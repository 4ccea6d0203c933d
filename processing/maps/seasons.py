"""Two seasons of a field compared: each season's cells interpolated
(:func:`processing.maps.surface.interpolate`: ordinary kriging with its
standard error where a variogram holds, IDW otherwise) onto one common grid,
the difference B - A per node and its combined standard error
sqrt(se_A^2 + se_B^2). A node's difference counts as a change only where it
is larger than ``z`` times that error (``z`` = 1: larger than the combined
error itself); elsewhere it is read as noise.

Only nodes both seasons worked (within ``max_dist_m`` of a cell of each) and,
given a clip, inside the boundary get a value.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from processing._num import FloatArray
from processing.maps.surface import Grid, KrigeParams, Surface, grid_for, interpolate, worked_mask

_KRIGE = KrigeParams()


@dataclass
class SeasonDifference:
    """B - A on a common grid (arrays (ny, nx), NaN where a node has no value)."""

    grid: Grid
    a: Surface
    b: Surface
    difference: FloatArray
    stderr: FloatArray
    #: |difference| > z x stderr
    significant: np.ndarray
    z: float

    @property
    def nodes(self) -> int:
        return int(np.isfinite(self.difference).sum())


def season_difference(
    a_xy: tuple[FloatArray, FloatArray, FloatArray],
    b_xy: tuple[FloatArray, FloatArray, FloatArray],
    epsg: int,
    name: str,
    unit: str,
    cell_m: float = 5.0,
    clip: Callable[[FloatArray, FloatArray], np.ndarray] | None = None,
    z: float = 1.0,
    params: KrigeParams = _KRIGE,
    seed: int = 0,
) -> SeasonDifference:
    """The difference of two seasons' (x m, y m, value) points on the grid covering both (``clip``: which
    node centres (x, y) to keep, e.g. those inside the field's boundary)."""
    xa, ya, va = (np.asarray(v, dtype=np.float64) for v in a_xy)
    xb, yb, vb = (np.asarray(v, dtype=np.float64) for v in b_xy)
    oka = np.isfinite(xa) & np.isfinite(ya) & np.isfinite(va)
    okb = np.isfinite(xb) & np.isfinite(yb) & np.isfinite(vb)
    if not oka.any() or not okb.any():
        raise ValueError("each season needs cells with a position and a value")
    xa, ya, va, xb, yb, vb = xa[oka], ya[oka], va[oka], xb[okb], yb[okb], vb[okb]
    grid = grid_for(np.concatenate((xa, xb)), np.concatenate((ya, yb)), epsg, cell_m)
    mask = worked_mask(xa, ya, grid, params.max_dist_m) & worked_mask(xb, yb, grid, params.max_dist_m)
    if clip is not None:
        gx, gy = grid.centres()
        mask &= np.asarray(clip(gx.ravel(), gy.ravel()), dtype=bool).reshape(mask.shape)
    sa = interpolate(f"{name} A", unit, xa, ya, va, grid, mask, params, seed)
    sb = interpolate(f"{name} B", unit, xb, yb, vb, grid, mask, params, seed)
    d = sb.values - sa.values
    se = np.sqrt(sa.stderr**2 + sb.stderr**2)
    sig = np.isfinite(d) & np.isfinite(se) & (np.abs(d) > z * se)
    return SeasonDifference(grid, sa, sb, d, se, sig, z)
