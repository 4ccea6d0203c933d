"""Two seasons of a field compared: each season's cells interpolated
(:func:`processing.maps.surface.interpolate`: ordinary kriging with its
standard error where a variogram holds, IDW otherwise) onto one common grid,
the difference B - A per node and its combined standard error
sqrt(se_A^2 + se_B^2). A node's difference counts as a change only where it
is larger than ``z`` times that error (``z`` = 1: larger than the combined
error itself); elsewhere it is read as noise.

Only nodes both seasons worked (within ``max_dist_m`` of a cell of each) and,
given a clip, inside the boundary get a value.

The variograms are fitted as :func:`processing.maps.surface.fit_variogram`
does (GSTools' experimental variogram on a seeded sample, a spherical and an
exponential model with a nugget, the better r^2 kept, the same rules for
trusting it) but by SciPy's ``curve_fit`` on the models' closed forms with
sigma = 1 / sqrt(pairs) instead of GSTools' ``fit_variogram``, which spends
a second per model in its parameter checks: a season difference is asked for
interactively.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from processing._num import FloatArray
from processing.maps.surface import (
    IDW,
    ORDINARY_KRIGING,
    Grid,
    KrigeParams,
    Surface,
    Variogram,
    VariogramRules,
    grid_for,
    idw,
    krige,
    worked_mask,
)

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
    sa = _surface(f"{name} A", unit, xa, ya, va, grid, mask, params, seed)
    sb = _surface(f"{name} B", unit, xb, yb, vb, grid, mask, params, seed)
    d = sb.values - sa.values
    se = np.sqrt(sa.stderr**2 + sb.stderr**2)
    sig = np.isfinite(d) & np.isfinite(se) & (np.abs(d) > z * se)
    if not (sa.method == ORDINARY_KRIGING and sb.method == ORDINARY_KRIGING):
        # IDW's spread of the neighbours is no estimation error: no change is called significant by it
        sig = np.zeros_like(sig)
    return SeasonDifference(grid, sa, sb, d, se, sig, z)


def _surface(name: str, unit: str, x: FloatArray, y: FloatArray, v: FloatArray, grid: Grid, mask: np.ndarray,
             params: KrigeParams, seed: int) -> Surface:  # fmt: skip
    vg = fit_variogram_fast(x, y, v, seed=seed)
    if vg.usable:
        est, var = krige(x, y, v, grid, vg, mask, params)
        return Surface(name, unit, grid, est, np.sqrt(var), ORDINARY_KRIGING, vg, "kriging standard error")
    est, sd = idw(x, y, v, grid, mask, params)
    return Surface(name, unit, grid, est, sd, IDW, vg, "IDW: weighted SD of the neighbours (no error model)")


def _model(name: str, h: FloatArray, psill: float, ls: float, nugget: float) -> FloatArray:
    r = np.asarray(h, dtype=np.float64) / max(ls, 1e-9)
    cor = 1.0 - np.minimum(r, 1.0) * (1.5 - 0.5 * np.minimum(r, 1.0) ** 2) if name == "spherical" else np.exp(-r)
    out: FloatArray = nugget + psill * (1.0 - cor)
    return out


def fit_variogram_fast(
    x_m: FloatArray, y_m: FloatArray, value: FloatArray, bins: int = 12, vario_sample: int = 1200, seed: int = 0,
    rules: VariogramRules = VariogramRules(),  # noqa: B008 (frozen)
) -> Variogram:
    """The variogram of the finite values, fitted with SciPy (see the module); as ``fit_variogram``'s."""
    import gstools as gs
    from scipy.optimize import curve_fit

    ok = np.isfinite(x_m) & np.isfinite(y_m) & np.isfinite(value)
    x, y, v = np.asarray(x_m)[ok], np.asarray(y_m)[ok], np.asarray(value)[ok]
    n = int(x.size)
    empty = np.zeros(0)

    def none(reason: str, c: FloatArray = empty, g: FloatArray = empty, p: np.ndarray = empty) -> Variogram:
        return Variogram("", math.nan, math.nan, math.nan, math.nan, math.nan, c, g, p, n, False, reason)

    if n < rules.min_points:
        return none(f"{n} points < {rules.min_points}")
    scale = float(np.std(v))
    if scale <= 0.0:
        return none("the values do not vary")
    diag = math.hypot(float(np.ptp(x)), float(np.ptp(y)))
    max_lag = min(100.0, max(diag / 3.0, 10.0))
    edges = np.linspace(0.0, max_lag, bins + 1)
    centres, gamma, pairs = gs.vario_estimate(
        (x, y), (v - float(np.mean(v))) / scale, edges, sampling_size=min(n, vario_sample), sampling_seed=seed,
        return_counts=True,
    )  # fmt: skip
    centres, gamma, pairs = np.asarray(centres), np.asarray(gamma), np.asarray(pairs)
    good = pairs >= rules.min_pairs
    if int(good.sum()) < rules.min_bins:
        return none(f"{int(good.sum())} lag bins with {rules.min_pairs}+ pairs < {rules.min_bins}", centres,
                    gamma * scale**2, pairs)  # fmt: skip
    h, g, w = centres[good], gamma[good], pairs[good].astype(np.float64)
    best: tuple[float, str, float, float, float] | None = None
    for name, eff in (("spherical", 1.0), ("exponential", 3.0)):
        def f(hh: FloatArray, psill: float, ls: float, nug: float, name: str = name) -> FloatArray:
            return _model(name, hh, psill, ls, nug)

        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                popt, _cov = curve_fit(f, h, g, p0=[0.8, max_lag / 5.0, 0.2], sigma=1.0 / np.sqrt(w),
                                       bounds=([0.0, max_lag / 50.0, 0.0], [np.inf, max_lag * 3.0 / eff, np.inf]),
                                       max_nfev=400)  # fmt: skip
        except (RuntimeError, ValueError):
            continue
        res = g - f(h, *popt)
        r2 = 1.0 - float(np.sum(res**2)) / max(float(np.sum((g - np.mean(g)) ** 2)), 1e-12)
        if best is None or r2 > best[0]:
            best = (r2, name, float(popt[2]) * scale**2, float(popt[0]) * scale**2, float(popt[1]))
    if best is None:
        return none("fit failed", centres, gamma * scale**2, pairs)
    r2, name, nugget, psill, ls = best
    why = ""
    if not r2 >= rules.min_r2:
        why = f"fit r^2 {r2:.2f} < {rules.min_r2:g}"
    elif psill < rules.min_structure * (psill + nugget):
        why = f"no spatial structure: partial sill {psill:.3g} < {rules.min_structure:g} of the sill"
    eff_range = ls * (3.0 if name == "exponential" else 1.0)
    return Variogram(name, nugget, psill, ls, eff_range, r2, centres, gamma * scale**2, pairs, n, not why,
                     why or "fitted")  # fmt: skip
