"""WGS84 to a metric UTM grid and back (pyproj): the zone of the field's
centre, north or south by its latitude, so that grid cells are square metres."""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from pyproj import Transformer

from processing._num import FloatArray


def utm_epsg(lat_deg: float, lon_deg: float) -> int:
    """EPSG code of the WGS84 / UTM zone holding (lat, lon): 326zz north, 327zz south."""
    if not (-80.0 <= lat_deg <= 84.0) or not (-180.0 <= lon_deg <= 180.0):
        raise ValueError(f"position ({lat_deg}, {lon_deg}) is outside the UTM zones")
    zone = min(int((lon_deg + 180.0) // 6.0) + 1, 60)
    return (32600 if lat_deg >= 0.0 else 32700) + zone


@lru_cache(maxsize=16)
def _transformer(src: str, dst: str) -> Transformer:
    return Transformer.from_crs(src, dst, always_xy=True)


def to_utm(lat_deg: FloatArray, lon_deg: FloatArray, epsg: int) -> tuple[FloatArray, FloatArray]:
    """(east_m, north_m) on the UTM grid ``epsg``."""
    tr = _transformer("EPSG:4326", f"EPSG:{epsg}")
    e, n = tr.transform(np.asarray(lon_deg, dtype=np.float64), np.asarray(lat_deg, dtype=np.float64))
    return np.asarray(e, dtype=np.float64), np.asarray(n, dtype=np.float64)


def from_utm(east_m: FloatArray, north_m: FloatArray, epsg: int) -> tuple[FloatArray, FloatArray]:
    """(lat_deg, lon_deg) of points on the UTM grid ``epsg``."""
    tr = _transformer(f"EPSG:{epsg}", "EPSG:4326")
    lon, lat = tr.transform(np.asarray(east_m, dtype=np.float64), np.asarray(north_m, dtype=np.float64))
    return np.asarray(lat, dtype=np.float64), np.asarray(lon, dtype=np.float64)
