"""Undulation: the ground's relative elevation from RTK altitude, corrected
for the antenna's height and the tractor's tilt; the field's slope removed
(a least-squares plane) as micro-relief; the roughness of the axle heights.

Tilt conventions: pitch positive nose-up (as tlog's attitude gives it),
roll positive right side down. The antenna sits ``antenna_height_m`` above
the ground along the tractor's vertical axis and ``antenna_ahead_m`` ahead
of (``antenna_right_m`` to the right of) the point about which the tractor
pitches (mid-wheelbase in tlog's attitude model). Tilted, its height above
that ground point is h cos(pitch) cos(roll) + a sin(pitch) - l sin(roll) cos(pitch),
and it stands h sin(pitch) behind and h sin(roll) to the right of it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from processing._num import FloatArray, Num


def _rad(x: Num) -> FloatArray:
    return np.radians(np.asarray(x, dtype=np.float64))


def _out(x: FloatArray) -> Num:
    return float(x) if x.ndim == 0 else x


def ground_elevation_m(
    alt_m: Num,
    antenna_height_m: float,
    pitch_deg: Num = 0.0,
    roll_deg: Num = 0.0,
    antenna_ahead_m: float = 0.0,
    antenna_right_m: float = 0.0,
) -> Num:
    """Elevation of the ground point under the tractor's reference (m), from the antenna's altitude."""
    p, r = _rad(pitch_deg), _rad(roll_deg)
    up = antenna_height_m * np.cos(p) * np.cos(r) + antenna_ahead_m * np.sin(p)
    up = up - antenna_right_m * np.sin(r) * np.cos(p)
    return _out(np.asarray(alt_m, dtype=np.float64) - up)


def ground_point(
    east_m: Num, north_m: Num, heading_deg: Num, antenna_height_m: float, pitch_deg: Num = 0.0, roll_deg: Num = 0.0
) -> tuple[Num, Num]:
    """(east_m, north_m) of the ground point under a tilted antenna: a nose-up
    pitch leans the mast back, a right-down roll leans it right."""
    fwd = antenna_height_m * np.sin(_rad(pitch_deg))  # ground point ahead of the antenna
    right = -antenna_height_m * np.sin(_rad(roll_deg))  # ground point right of the antenna
    h = _rad(heading_deg)
    e = np.asarray(east_m, dtype=np.float64) + fwd * np.sin(h) + right * np.cos(h)
    n = np.asarray(north_m, dtype=np.float64) + fwd * np.cos(h) - right * np.sin(h)
    return _out(e), _out(n)


@dataclass(frozen=True)
class Plane:
    """z = z0 + slope_e (e - e0) + slope_n (n - n0): the field's slope."""

    z0_m: float
    e0_m: float
    n0_m: float
    slope_e: float  #: m per m eastwards
    slope_n: float  #: m per m northwards

    def at(self, east_m: Num, north_m: Num) -> Num:
        return self.z0_m + self.slope_e * (east_m - self.e0_m) + self.slope_n * (north_m - self.n0_m)

    @property
    def slope_pct(self) -> float:
        """Steepest slope of the plane, %."""
        return float(np.hypot(self.slope_e, self.slope_n) * 100.0)


def fit_plane(east_m: FloatArray, north_m: FloatArray, z_m: FloatArray) -> Plane:
    """Least-squares plane through the finite points (at least 3, not all on a line)."""
    e, n, z = (np.asarray(a, dtype=np.float64) for a in (east_m, north_m, z_m))
    ok = np.isfinite(e) & np.isfinite(n) & np.isfinite(z)
    e, n, z = e[ok], n[ok], z[ok]
    if e.size < 3:
        raise ValueError(f"a plane needs 3 points or more, got {e.size}")
    e0, n0 = float(np.mean(e)), float(np.mean(n))
    a = np.column_stack((np.ones(e.size), e - e0, n - n0))
    coef, _res, rank, _sv = np.linalg.lstsq(a, z, rcond=None)
    if rank < 3:
        raise ValueError("the points lie on a line: no plane through them")
    return Plane(float(coef[0]), e0, n0, float(coef[1]), float(coef[2]))


def detrended(east_m: FloatArray, north_m: FloatArray, z_m: FloatArray, plane: Plane) -> FloatArray:
    """Micro-relief: elevation less the field's plane (m)."""
    return np.asarray(z_m, dtype=np.float64) - np.asarray(plane.at(east_m, north_m), dtype=np.float64)


def roughness_by_group(group: np.ndarray, t_s: FloatArray, fah_mm: FloatArray, rah_mm: FloatArray) -> FloatArray:
    """Per group label 0..G-1: RMS departure (mm) of the front and rear axle
    heights from their straight-line trend in time over the group, the two
    averaged (NaN for a group with fewer than 3 finite samples of both)."""
    g = np.asarray(group, dtype=np.int64)
    size = int(g.max()) + 1 if g.size else 0
    out = []
    for y in (fah_mm, rah_mm):
        yv = np.asarray(y, dtype=np.float64)
        ok = np.isfinite(yv) & (g >= 0)
        gi, ti, yi = g[ok], np.asarray(t_s, dtype=np.float64)[ok], yv[ok]
        cnt = np.bincount(gi, minlength=size).astype(np.float64)
        safe = np.where(cnt > 0, cnt, 1.0)
        tm = np.bincount(gi, ti, size) / safe
        ym = np.bincount(gi, yi, size) / safe
        dt, dy = ti - tm[gi], yi - ym[gi]
        sxx = np.bincount(gi, dt * dt, size)
        sxy = np.bincount(gi, dt * dy, size)
        syy = np.bincount(gi, dy * dy, size)
        with np.errstate(invalid="ignore", divide="ignore"):
            ss = syy - np.where(sxx > 0, sxy * sxy / sxx, 0.0)
            rms = np.sqrt(np.maximum(ss, 0.0) / safe)
        out.append(np.where(cnt >= 3, rms, np.nan))
    return np.asarray(0.5 * (out[0] + out[1]), dtype=np.float64)
