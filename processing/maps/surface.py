"""Interpolated surfaces on a metric grid: ordinary kriging with its
standard error, inverse-distance weighting where no variogram can be fitted.

- The grid is square cells of ``cell_m`` (2 m by default) on the field's UTM
  grid, aligned to multiples of the cell size; row 0 is the northern edge
  (as a GeoTIFF is laid out). Only nodes within ``max_dist_m`` of a data
  point (the worked area) get a value; the rest are NaN.
- The variogram is estimated with GSTools (``vario_estimate`` in 12 lag bins
  out to a third of the field's diagonal, at most 100 m, on a seeded
  sample of at most ``vario_sample`` points, so that 60,000 cells take a
  fraction of a second) and a spherical and an exponential model, each with
  a nugget, are fitted (``CovModel.fit_variogram``); the better fit (r^2) is
  kept. It is used when all of :class:`VariogramRules` hold.
- Ordinary kriging in a moving neighbourhood: the grid is cut into tiles of
  ``tile_m`` (16 m) and each tile is kriged from the data within a margin of
  it (the effective range, clipped to ``min_margin_m .. max_margin_m``: 10 m
  by default, about 80 cells of 5 m x 3.3 m around a tile), as
  precision-agriculture tools krige locally (CSIRO PAT: 90-100 neighbours).
  The nugget is taken as measurement error (the surface is the smooth
  signal, GSTools' ``exact=False, cond_err="nugget"``). The system is solved
  in covariance form, with one Cholesky factor of S per tile: for
  data covariance S (partial sill covariances plus the nugget on the
  diagonal) and target covariances k, the GLS mean m = 1'S^-1 z / 1'S^-1 1,
  estimate = m + k'S^-1 (z - m 1), and kriging variance = c(0) - k'S^-1 k
  + (1 - 1'S^-1 k)^2 / 1'S^-1 1 (the ordinary-kriging variance, the Lagrange
  term included). GSTools' own ``krige.Ordinary`` solves the same
  system for all the data at once, which cannot hold a field's 60,000
  cells; the tests check that both give the same surface and variance.
- IDW: the ``idw_neighbours`` nearest points, weights 1/d^``idw_power``; its
  "standard error" surface is the weighted standard deviation of those
  neighbours about the estimate (IDW has no error model: named as such).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field

import numpy as np
from scipy.linalg.lapack import dpotrf, dpotrs
from scipy.spatial import cKDTree

from processing._num import FloatArray

ORDINARY_KRIGING = "ordinary-kriging"
IDW = "idw"


@dataclass(frozen=True)
class Grid:
    """A north-up grid on a projected CRS: node (row, col) is the centre of
    the cell whose west edge is x0 + col * cell_m and north edge y0 - row * cell_m."""

    x0_m: float  #: west edge
    y0_m: float  #: north edge
    cell_m: float
    nx: int
    ny: int
    epsg: int

    def centres(self) -> tuple[FloatArray, FloatArray]:
        """(x, y) of every node, arrays (ny, nx)."""
        xs = self.x0_m + (np.arange(self.nx) + 0.5) * self.cell_m
        ys = self.y0_m - (np.arange(self.ny) + 0.5) * self.cell_m
        x, y = np.meshgrid(xs, ys)
        return x, y

    @property
    def area_ha_per_node(self) -> float:
        return self.cell_m * self.cell_m / 10_000.0


def grid_for(x_m: FloatArray, y_m: FloatArray, epsg: int, cell_m: float = 2.0, pad_m: float = 4.0) -> Grid:
    """The grid covering the points with ``pad_m`` to spare, aligned to multiples of ``cell_m``."""
    ok = np.isfinite(x_m) & np.isfinite(y_m)
    if not ok.any():
        raise ValueError("no finite positions to lay a grid over")
    x, y = np.asarray(x_m)[ok], np.asarray(y_m)[ok]
    x0 = math.floor((float(x.min()) - pad_m) / cell_m) * cell_m
    x1 = math.ceil((float(x.max()) + pad_m) / cell_m) * cell_m
    y0 = math.floor((float(y.min()) - pad_m) / cell_m) * cell_m
    y1 = math.ceil((float(y.max()) + pad_m) / cell_m) * cell_m
    return Grid(x0, y1, cell_m, round((x1 - x0) / cell_m), round((y1 - y0) / cell_m), epsg)


def worked_mask(x_m: FloatArray, y_m: FloatArray, grid: Grid, max_dist_m: float) -> np.ndarray:
    """True for nodes within ``max_dist_m`` of a data point, array (ny, nx)."""
    ok = np.isfinite(x_m) & np.isfinite(y_m)
    tree = cKDTree(np.column_stack((np.asarray(x_m)[ok], np.asarray(y_m)[ok])))
    gx, gy = grid.centres()
    d, _ = tree.query(np.column_stack((gx.ravel(), gy.ravel())), k=1, distance_upper_bound=max_dist_m)
    return np.asarray(np.isfinite(d).reshape(grid.ny, grid.nx))


@dataclass(frozen=True)
class VariogramRules:
    """When a fitted variogram is trusted for kriging."""

    min_points: int = 30
    min_bins: int = 5  #: bins with at least min_pairs pairs
    min_pairs: int = 30
    min_r2: float = 0.5
    #: partial sill / (partial sill + nugget): a nugget over 75 % of the sill is weak spatial
    #: dependence (Cambardella et al. 1994)
    min_structure: float = 0.25

    def describe(self) -> str:
        return (
            f"kriging when >= {self.min_points} points, >= {self.min_bins} lag bins of >= {self.min_pairs} pairs, "
            f"fit r^2 >= {self.min_r2:g} and partial sill >= {self.min_structure:g} of the sill; otherwise IDW"
        )


@dataclass(frozen=True)
class Variogram:
    """The experimental variogram and the model fitted to it."""

    model: str  #: "spherical", "exponential" or "" when none could be fitted
    nugget: float
    partial_sill: float
    len_scale_m: float
    effective_range_m: float
    r2: float
    bin_centres_m: FloatArray
    gamma: FloatArray
    pairs: np.ndarray
    points: int
    usable: bool
    reason: str

    def model_gamma(self, h_m: FloatArray) -> FloatArray:
        """The fitted model's semivariance at lags ``h_m`` (nugget included for h > 0)."""
        h = np.asarray(h_m, dtype=np.float64)
        if not self.model:
            return np.full(h.shape, np.nan)
        return np.asarray(self.nugget + self.partial_sill - _cov(self, h) * 1.0, dtype=np.float64)

    def describe(self) -> str:
        if not self.model:
            return f"no variogram ({self.reason})"
        return (
            f"{self.model} variogram: nugget {self.nugget:.4g}, partial sill {self.partial_sill:.4g}, "
            f"range {self.effective_range_m:.1f} m, r^2 {self.r2:.2f}"
        )


def _cov(v: Variogram, h: FloatArray) -> FloatArray:
    """Partial covariance c(h) = partial sill x correlation (no nugget)."""
    r = np.asarray(h, dtype=np.float64) * (1.0 / max(v.len_scale_m, 1e-9))
    if v.model == "spherical":
        np.minimum(r, 1.0, out=r)
        cor = 1.0 - r * (1.5 - 0.5 * r * r)
    else:
        cor = np.exp(-r)
    cor *= v.partial_sill
    return cor


def fit_variogram(
    x_m: FloatArray,
    y_m: FloatArray,
    value: FloatArray,
    max_lag_m: float | None = None,
    bins: int = 12,
    vario_sample: int = 1200,
    seed: int = 0,
    rules: VariogramRules = VariogramRules(),
) -> Variogram:
    """Estimate and fit the variogram of the finite values (GSTools)."""
    import gstools as gs  # a second to import: only where a surface is made

    ok = np.isfinite(x_m) & np.isfinite(y_m) & np.isfinite(value)
    x, y, v = np.asarray(x_m)[ok], np.asarray(y_m)[ok], np.asarray(value)[ok]
    empty = np.zeros(0)
    n = int(x.size)

    def none(
        reason: str, centres: FloatArray = empty, gamma: FloatArray = empty, pairs: np.ndarray = empty
    ) -> Variogram:
        return Variogram("", math.nan, math.nan, math.nan, math.nan, math.nan, centres, gamma, pairs, n, False, reason)

    if n < rules.min_points:
        return none(f"{n} points < {rules.min_points}")
    if float(np.std(v)) <= 0.0:
        return none("the values do not vary")
    if max_lag_m is None:
        diag = math.hypot(float(np.ptp(x)), float(np.ptp(y)))
        max_lag_m = min(100.0, max(diag / 3.0, 10.0))  # lags beyond a third of the field have few pairs
    edges = np.linspace(0.0, max_lag_m, bins + 1)
    scale = float(np.std(v))  # fitted on unit variance: the optimiser converges whatever the unit
    centres, gamma, pairs = gs.vario_estimate(
        (x, y), (v - float(np.mean(v))) / scale, edges, sampling_size=min(n, vario_sample), sampling_seed=seed,
        return_counts=True,
    )  # fmt: skip
    centres, gamma, pairs = np.asarray(centres), np.asarray(gamma) * scale**2, np.asarray(pairs)
    good = pairs >= rules.min_pairs
    if int(good.sum()) < rules.min_bins:
        why = f"{int(good.sum())} lag bins with {rules.min_pairs}+ pairs < {rules.min_bins}"
        return none(why, centres, gamma, pairs)
    best: tuple[float, str, float, float, float] | None = None
    reason = "fit failed"
    for name, cls, eff in (("spherical", gs.Spherical, 1.0), ("exponential", gs.Exponential, 3.0)):
        model = cls(dim=2, var=0.8, len_scale=max_lag_m / 5.0, nugget=0.2)
        model.len_scale_bounds = [max_lag_m / 50.0, max_lag_m * 3.0 / eff]
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                _para, _cov_m, r2 = model.fit_variogram(
                    centres[good],
                    gamma[good] / scale**2,
                    nugget=True,
                    weights=pairs[good].astype(np.float64),
                    init_guess={"var": 0.8, "len_scale": max_lag_m / 5.0, "nugget": 0.2},
                    return_r2=True,
                    max_eval=400,
                )
        except (RuntimeError, ValueError) as e:  # curve_fit did not converge
            reason = f"{name} fit failed: {e}"
            continue
        r2 = float(r2)
        if best is None or r2 > best[0]:
            best = (r2, name, float(model.nugget) * scale**2, float(model.var) * scale**2, float(model.len_scale))
    if best is None:
        return none(reason, centres, gamma, pairs)
    r2, name, nugget, psill, ls = best
    eff = ls * (3.0 if name == "exponential" else 1.0)
    why = ""
    if not r2 >= rules.min_r2:
        why = f"fit r^2 {r2:.2f} < {rules.min_r2:g}"
    elif psill < rules.min_structure * (psill + nugget):
        why = f"no spatial structure: partial sill {psill:.3g} < {rules.min_structure:g} of the sill"
    return Variogram(name, nugget, psill, ls, eff, r2, centres, gamma, pairs, n, not why, why or "fitted")


@dataclass(frozen=True)
class KrigeParams:
    """The moving neighbourhood and the IDW fallback."""

    tile_m: float = 16.0
    min_margin_m: float = 10.0
    max_margin_m: float = 10.0
    max_dist_m: float = 5.0
    idw_neighbours: int = 12
    idw_power: float = 2.0


@dataclass
class Surface:
    """One interpolated layer on a grid (NaN outside the worked area)."""

    name: str
    unit: str
    grid: Grid
    values: FloatArray
    stderr: FloatArray
    method: str  #: ORDINARY_KRIGING or IDW
    variogram: Variogram
    stderr_kind: str
    notes: dict[str, str] = field(default_factory=dict)

    def describe(self) -> str:
        how = self.variogram.describe() if self.method == ORDINARY_KRIGING else f"IDW ({self.variogram.reason})"
        return f"{self.name}: {self.method}; {how}"


def _buckets(x: FloatArray, y: FloatArray, grid: Grid, size_m: float) -> tuple[np.ndarray, np.ndarray, int, int]:
    """Data sorted into square buckets of the tile size: (order, starts, nbx, nby)."""
    nbx = max(1, math.ceil(grid.nx * grid.cell_m / size_m))
    nby = max(1, math.ceil(grid.ny * grid.cell_m / size_m))
    bx = np.clip(((x - grid.x0_m) // size_m).astype(np.int64), 0, nbx - 1)
    by = np.clip(((grid.y0_m - y) // size_m).astype(np.int64), 0, nby - 1)
    key = by * nbx + bx
    order = np.argsort(key, kind="stable")
    starts = np.searchsorted(key[order], np.arange(nbx * nby + 1))
    return order, starts, nbx, nby


def krige(
    x_m: FloatArray,
    y_m: FloatArray,
    value: FloatArray,
    grid: Grid,
    variogram: Variogram,
    mask: np.ndarray,
    params: KrigeParams = KrigeParams(),
) -> tuple[FloatArray, FloatArray]:
    """Ordinary kriging of the finite values onto the masked nodes: (estimate, variance), arrays (ny, nx)."""
    ok = np.isfinite(x_m) & np.isfinite(y_m) & np.isfinite(value)
    x, y, v = np.asarray(x_m)[ok], np.asarray(y_m)[ok], np.asarray(value)[ok]
    est = np.full((grid.ny, grid.nx), np.nan)
    var = np.full((grid.ny, grid.nx), np.nan)
    margin = min(max(variogram.effective_range_m, params.min_margin_m), params.max_margin_m)
    tile_nodes = max(1, round(params.tile_m / grid.cell_m))
    tile_m = tile_nodes * grid.cell_m
    reach = math.ceil(margin / tile_m)
    order, starts, nbx, nby = _buckets(x, y, grid, tile_m)
    xs, ys, vs = x[order], y[order], v[order]
    gx, gy = grid.centres()
    c0 = variogram.partial_sill
    nugget = variogram.nugget
    jitter = 1e-9 * (c0 + nugget)
    for ty in range(math.ceil(grid.ny / tile_nodes)):
        r0, r1 = ty * tile_nodes, min((ty + 1) * tile_nodes, grid.ny)
        for tx in range(math.ceil(grid.nx / tile_nodes)):
            q0, q1 = tx * tile_nodes, min((tx + 1) * tile_nodes, grid.nx)
            m = mask[r0:r1, q0:q1]
            if not m.any():
                continue
            parts = []
            for by in range(max(0, ty - reach), min(nby, ty + reach + 1)):
                a = starts[by * nbx + max(0, tx - reach)]
                b = starts[by * nbx + min(nbx - 1, tx + reach) + 1]
                if b > a:
                    parts.append(np.arange(a, b))
            if not parts:
                continue
            idx = np.concatenate(parts)
            px, py = gx[r0:r1, q0:q1][m], gy[r0:r1, q0:q1][m]
            sel = (
                (xs[idx] >= px.min() - margin)
                & (xs[idx] <= px.max() + margin)
                & (ys[idx] >= py.min() - margin)
                & (ys[idx] <= py.max() + margin)
            )
            idx = idx[sel]
            if idx.size < 2:
                continue
            cx, cy, z = xs[idx], ys[idx], vs[idx]
            e_t, v_t = _ok_solve(cx, cy, z, px, py, variogram, c0, nugget, jitter)
            est[r0:r1, q0:q1][m] = e_t
            var[r0:r1, q0:q1][m] = v_t
    return est, var


def _ok_solve(
    cx: FloatArray,
    cy: FloatArray,
    z: FloatArray,
    px: FloatArray,
    py: FloatArray,
    vg: Variogram,
    c0: float,
    nugget: float,
    jitter: float,
) -> tuple[FloatArray, FloatArray]:
    """Ordinary kriging of z at (cx, cy) onto (px, py) in covariance form (see the module)."""
    n = cx.size
    d = np.hypot(cx[:, None] - cx[None, :], cy[:, None] - cy[None, :])
    s = _cov(vg, d)
    s.flat[:: n + 1] += nugget + jitter
    rhs = np.empty((n, px.size + 2))
    rhs[:, 0] = z
    rhs[:, 1] = 1.0
    rhs[:, 2:] = _cov(vg, np.hypot(cx[:, None] - px[None, :], cy[:, None] - py[None, :]))
    lo, info = dpotrf(s, lower=1, clean=0, overwrite_a=1)
    if info != 0:  # not positive definite in floating point: a little more on the diagonal
        s = _cov(vg, d)
        s.flat[:: n + 1] += nugget + 1e-6 * (c0 + nugget)
        lo, info = dpotrf(s, lower=1, clean=0, overwrite_a=1)
        if info != 0:
            raise np.linalg.LinAlgError("kriging matrix is not positive definite")
    # one Cholesky factor per tile, then S^-1 applied to the data, the ones and every node's k at once
    si_k, _info = dpotrs(lo, rhs, lower=1)  # columns: S^-1 z, S^-1 1, S^-1 k_j
    a, u, w = si_k[:, 0], si_k[:, 1], si_k[:, 2:]
    uu = float(rhs[:, 1] @ u)  # 1' S^-1 1
    mean = float(rhs[:, 1] @ a) / uu  # the GLS mean: 1' S^-1 z / 1' S^-1 1
    k = rhs[:, 2:]
    est = mean + (a - mean * u) @ k
    uw = u @ k  # 1' S^-1 k_j
    var = c0 - np.einsum("ij,ij->j", k, w) + (1.0 - uw) ** 2 / uu
    return np.asarray(est, dtype=np.float64), np.asarray(np.maximum(var, 0.0), dtype=np.float64)


def idw(
    x_m: FloatArray,
    y_m: FloatArray,
    value: FloatArray,
    grid: Grid,
    mask: np.ndarray,
    params: KrigeParams = KrigeParams(),
) -> tuple[FloatArray, FloatArray]:
    """Inverse-distance weighting onto the masked nodes: (estimate, weighted SD of the neighbours)."""
    ok = np.isfinite(x_m) & np.isfinite(y_m) & np.isfinite(value)
    x, y, v = np.asarray(x_m)[ok], np.asarray(y_m)[ok], np.asarray(value)[ok]
    est = np.full((grid.ny, grid.nx), np.nan)
    sd = np.full((grid.ny, grid.nx), np.nan)
    if not x.size:
        return est, sd
    gx, gy = grid.centres()
    k = min(params.idw_neighbours, x.size)
    tree = cKDTree(np.column_stack((x, y)))
    d, i = tree.query(np.column_stack((gx[mask], gy[mask])), k=k)
    d, i = d.reshape(-1, k), i.reshape(-1, k)
    w = 1.0 / np.maximum(d, 1e-6) ** params.idw_power
    w /= w.sum(axis=1, keepdims=True)
    vals = v[i]
    e = np.sum(w * vals, axis=1)
    est[mask] = e
    sd[mask] = np.sqrt(np.sum(w * (vals - e[:, None]) ** 2, axis=1))
    return est, sd


def interpolate(
    name: str,
    unit: str,
    x_m: FloatArray,
    y_m: FloatArray,
    value: FloatArray,
    grid: Grid,
    mask: np.ndarray,
    params: KrigeParams = KrigeParams(),
    seed: int = 0,
    rules: VariogramRules = VariogramRules(),
    method: str = "auto",
) -> Surface:
    """A surface of ``value``: ordinary kriging where a variogram is usable, IDW otherwise
    (``method`` "auto", or "idw" to ask for IDW)."""
    vg = fit_variogram(x_m, y_m, value, seed=seed, rules=rules)
    if method != "idw" and vg.usable:
        est, var = krige(x_m, y_m, value, grid, vg, mask, params)
        return Surface(name, unit, grid, est, np.sqrt(var), ORDINARY_KRIGING, vg, "kriging standard error")
    if method == "idw":
        vg = Variogram(vg.model, vg.nugget, vg.partial_sill, vg.len_scale_m, vg.effective_range_m, vg.r2,
                       vg.bin_centres_m, vg.gamma, vg.pairs, vg.points, vg.usable, "IDW asked for")  # fmt: skip
    est, sd = idw(x_m, y_m, value, grid, mask, params)
    return Surface(name, unit, grid, est, sd, IDW, vg, "IDW: weighted SD of the neighbours (no error model)")
