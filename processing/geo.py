"""WGS84 latitude/longitude to local east/north metres and back, about an
origin: the equirectangular approximation, good to a few millimetres over a
field of a few kilometres. Floats or numpy arrays alike."""

from __future__ import annotations

import math

import numpy as np

from processing._num import FloatArray

EARTH_RADIUS_M = 6_371_000.0


def to_local(
    lat_deg: FloatArray, lon_deg: FloatArray, lat0_deg: float, lon0_deg: float
) -> tuple[FloatArray, FloatArray]:
    """(east_m, north_m) of points about the origin (lat0, lon0)."""
    c = math.cos(math.radians(lat0_deg))
    east = np.radians(np.asarray(lon_deg, dtype=np.float64) - lon0_deg) * EARTH_RADIUS_M * c
    north = np.radians(np.asarray(lat_deg, dtype=np.float64) - lat0_deg) * EARTH_RADIUS_M
    return east, north


def to_wgs84(
    east_m: FloatArray, north_m: FloatArray, lat0_deg: float, lon0_deg: float
) -> tuple[FloatArray, FloatArray]:
    """(lat_deg, lon_deg) of local points about the origin (lat0, lon0)."""
    c = math.cos(math.radians(lat0_deg))
    lat = lat0_deg + np.degrees(np.asarray(north_m, dtype=np.float64) / EARTH_RADIUS_M)
    lon = lon0_deg + np.degrees(np.asarray(east_m, dtype=np.float64) / (EARTH_RADIUS_M * c))
    return lat, lon
