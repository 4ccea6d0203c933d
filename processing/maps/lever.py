"""Where the tine worked: the GNSS antenna's position moved by the
antenna-to-tine lever arm, turned by the heading.

Conventions (metric, local or projected east/north metres):

- ``heading_deg`` is the compass direction of travel: degrees clockwise from
  grid north (0 = north, 90 = east), as a GNSS track over ground is;
- ``tine_behind_m`` is how far the tine sits behind the antenna along the
  direction of travel (positive behind: about 2.8 m on the preset tractor);
- ``tine_right_m`` is how far it sits to the right of the antenna across the
  direction of travel (positive right).

The forward unit vector is (sin h, cos h) in (east, north), the right one
(cos h, -sin h). The arm is taken horizontal: the antenna's sway with pitch
and roll (height x tilt, some 5 cm per degree at 3 m) is left to the
undulation module, which needs it for height, not for placing 5 m cells.
"""

from __future__ import annotations

import math

import numpy as np

from processing._num import FloatArray, Num


def tine_position(
    east_m: Num, north_m: Num, heading_deg: Num, tine_behind_m: float, tine_right_m: float = 0.0
) -> tuple[Num, Num]:
    """(east_m, north_m) of the tine from the antenna's position and the heading."""
    if isinstance(east_m, float | int) and isinstance(north_m, float | int) and isinstance(heading_deg, float | int):
        h = math.radians(heading_deg)
        s, c = math.sin(h), math.cos(h)
        return (
            float(east_m) - tine_behind_m * s + tine_right_m * c,
            float(north_m) - tine_behind_m * c - tine_right_m * s,
        )
    h_a = np.radians(np.asarray(heading_deg, dtype=np.float64))
    s_a, c_a = np.sin(h_a), np.cos(h_a)
    e = np.asarray(east_m, dtype=np.float64) - tine_behind_m * s_a + tine_right_m * c_a
    n = np.asarray(north_m, dtype=np.float64) - tine_behind_m * c_a - tine_right_m * s_a
    return e, n


def heading_from_track(
    east_m: FloatArray, north_m: FloatArray, half_window: int = 1, min_step_m: float = 0.05
) -> FloatArray:
    """Compass heading (deg) of travel at each point of a track, from the
    positions ``half_window`` points either side (one-sided at the ends): a
    window covering about a metre of travel keeps centimetre noise out.
    Where the tractor moved less than ``min_step_m`` across the window the
    heading is carried from the previous point (NaN before the first real
    move): a heading from noise is no heading."""
    e = np.asarray(east_m, dtype=np.float64)
    n = np.asarray(north_m, dtype=np.float64)
    out = np.full(e.shape, np.nan)
    if e.size < 2:
        return out
    k = np.arange(e.size)
    hi = np.minimum(k + max(half_window, 1), e.size - 1)
    lo = np.maximum(k - max(half_window, 1), 0)
    de, dn = e[hi] - e[lo], n[hi] - n[lo]
    ok = np.hypot(de, dn) >= min_step_m
    out[ok] = np.degrees(np.arctan2(de[ok], dn[ok])) % 360.0
    # carry the last good heading forward over standstills
    idx = np.where(ok, k, -1)
    np.maximum.accumulate(idx, out=idx)
    good = idx >= 0
    out[good] = out[idx[good]]
    return out


def yaw_rate_deg_s(heading_deg: FloatArray, t_s: FloatArray, half_window: int = 1) -> FloatArray:
    """Rate of change of heading (deg/s, wrapped so 359 -> 1 is +2), from the
    headings ``half_window`` samples either side (one-sided at the ends)."""
    h = np.asarray(heading_deg, dtype=np.float64)
    t = np.asarray(t_s, dtype=np.float64)
    out = np.full(h.shape, np.nan)
    if h.size < 2:
        return out
    k = np.arange(h.size)
    hi = np.minimum(k + max(half_window, 1), h.size - 1)
    lo = np.maximum(k - max(half_window, 1), 0)
    dh = (h[hi] - h[lo] + 180.0) % 360.0 - 180.0
    dt = t[hi] - t[lo]
    with np.errstate(invalid="ignore", divide="ignore"):
        out[:] = np.where(dt > 0, dh / dt, np.nan)
    return out
