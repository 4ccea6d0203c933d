"""Field boundaries and seasons: which field a pass ran in (the share of its
track inside each boundary), a boundary's area, and the season (work
campaign) a time falls in.

Geometry is WGS84 (lon, lat) as WKT, measured in local metres about the
boundary's centre (an equirectangular projection: under 0.1 % off across a
few kilometres, far below a GNSS track's own error at field scale).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from datetime import UTC, datetime

import numpy as np
import shapely
from shapely import wkt as shapely_wkt
from shapely.geometry.base import BaseGeometry

from processing.errors import TlogError

#: a pass belongs to the field holding at least this share of its track
MIN_SHARE = 0.5
EARTH_RADIUS_M = 6_371_008.8


class BoundaryError(TlogError, ValueError):
    """A boundary that cannot be used: says why."""


def _local(geom: BaseGeometry, lat0: float, lon0: float) -> BaseGeometry:
    k = math.cos(math.radians(lat0))

    def f(xy: np.ndarray) -> np.ndarray:
        out = np.empty_like(xy)
        out[:, 0] = np.radians(xy[:, 0] - lon0) * EARTH_RADIUS_M * k
        out[:, 1] = np.radians(xy[:, 1] - lat0) * EARTH_RADIUS_M
        return out

    return shapely.transform(geom, f)


@dataclass(frozen=True)
class Boundary:
    """A field's boundary in local metres about its centre (for shares and areas)."""

    field_id: int
    lat0_deg: float
    lon0_deg: float
    local: BaseGeometry
    #: (lon min, lat min, lon max, lat max), deg: tracks wholly outside it are not measured
    bbox: tuple[float, float, float, float] = (-math.inf, -math.inf, math.inf, math.inf)

    @classmethod
    def from_wkt(cls, field_id: int, text: str) -> Boundary:
        g = parse_boundary(text)
        c = g.centroid
        loc = _local(g, float(c.y), float(c.x))
        shapely.prepare(loc)
        x0, y0, x1, y1 = (float(v) for v in g.bounds)
        return cls(field_id, float(c.y), float(c.x), loc, (x0, y0, x1, y1))

    def share(self, lat_deg: np.ndarray, lon_deg: np.ndarray) -> float:
        """The share (0..1) of the track's length inside the boundary (one point: inside or not)."""
        lat, lon = np.asarray(lat_deg, dtype=np.float64), np.asarray(lon_deg, dtype=np.float64)
        ok = np.isfinite(lat) & np.isfinite(lon)
        lat, lon = lat[ok], lon[ok]
        if lat.size == 0:
            return 0.0
        x0, y0, x1, y1 = self.bbox
        if lon.max() < x0 or lon.min() > x1 or lat.max() < y0 or lat.min() > y1:
            return 0.0
        k = math.cos(math.radians(self.lat0_deg))
        x = np.radians(lon - self.lon0_deg) * EARTH_RADIUS_M * k
        y = np.radians(lat - self.lat0_deg) * EARTH_RADIUS_M
        if lat.size == 1 or float(np.hypot(np.ptp(x), np.ptp(y))) == 0.0:
            return 1.0 if bool(self.local.covers(shapely.Point(float(x[0]), float(y[0])))) else 0.0
        line = shapely.LineString(np.column_stack((x, y)))
        return float(min(1.0, line.intersection(self.local).length / line.length))


def parse_boundary(text: str) -> BaseGeometry:
    """A (Multi)Polygon from WKT, made valid; :class:`BoundaryError` if it is not an area."""
    try:
        g = shapely_wkt.loads(text)
    except Exception as exc:  # shapely's GEOSException and friends
        raise BoundaryError(f"not a WKT geometry: {exc}") from None
    if g.geom_type not in ("Polygon", "MultiPolygon"):
        raise BoundaryError(f"a boundary is a Polygon or MultiPolygon, not a {g.geom_type}")
    if not g.is_valid:
        g = shapely.make_valid(g)
        polys = [p for p in getattr(g, "geoms", [g]) if p.geom_type in ("Polygon", "MultiPolygon")]
        g = shapely.union_all(polys) if polys else shapely.MultiPolygon()
    if g.is_empty or g.area == 0.0:
        raise BoundaryError("the boundary encloses no area")
    return g


def multipolygon_wkt(polys: Sequence[BaseGeometry]) -> str:
    """One MULTIPOLYGON WKT (lon lat, 8 decimals: about 1 mm) of the polygons' union."""
    u = shapely.union_all([parse_boundary(p.wkt) for p in polys])
    if u.geom_type == "Polygon":
        u = shapely.MultiPolygon([u])
    elif u.geom_type != "MultiPolygon":
        u = shapely.MultiPolygon([p for p in u.geoms if p.geom_type == "Polygon"])
    return str(shapely.to_wkt(u, rounding_precision=8, trim=True))


def area_ha(text: str) -> float:
    """The boundary's area, ha."""
    b = Boundary.from_wkt(0, text)
    return float(b.local.area) / 10_000.0


def assign(boundaries: Sequence[Boundary], lat_deg: np.ndarray, lon_deg: np.ndarray) -> tuple[int | None, float]:
    """(field id, share inside it) of the field holding the largest share of the track, when that share is at
    least :data:`MIN_SHARE`; (None, the largest share) when the track lies outside every boundary."""
    best: tuple[int | None, float] = (None, 0.0)
    for b in boundaries:
        s = b.share(lat_deg, lon_deg)
        if s > best[1]:
            best = (b.field_id, s)
    if best[1] < MIN_SHARE:
        return None, best[1]
    return best


def inside(text: str, lat_deg: np.ndarray, lon_deg: np.ndarray) -> np.ndarray:
    """Which points lie inside (or on) the boundary (a bool array)."""
    g = parse_boundary(text)
    lat, lon = np.asarray(lat_deg, dtype=np.float64), np.asarray(lon_deg, dtype=np.float64)
    out = np.zeros(lat.shape, dtype=bool)
    ok = np.isfinite(lat) & np.isfinite(lon)
    if ok.any():
        shapely.prepare(g)
        out[ok] = shapely.covers(g, shapely.points(lon[ok], lat[ok]))
    return out


# --- seasons -------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class SeasonRule:
    """A season is one work campaign: from ``month``-``day`` (UTC) for a year; named by the year it starts."""

    month: int = 1
    day: int = 1

    def __post_init__(self) -> None:
        try:
            datetime(2001, self.month, self.day)  # a non-leap year: no 29 February
        except ValueError:
            raise BoundaryError(f"a season cannot start on {self.month:02d}-{self.day:02d}") from None

    @classmethod
    def parse(cls, text: str) -> SeasonRule:
        """From ``MM-DD`` (e.g. ``08-01``: a campaign from August to July)."""
        try:
            m, d = (int(x) for x in text.strip().split("-"))
        except ValueError:
            raise BoundaryError(f"a season start is MM-DD, not {text!r}") from None
        return cls(m, d)

    def season(self, t_ns: int) -> int:
        """The season a time (UTC ns) falls in."""
        t = datetime.fromtimestamp(t_ns // 1_000_000_000, UTC)  # whole seconds: t_ns / 1e9 rounds up at the edge
        return t.year if (t.month, t.day) >= (self.month, self.day) else t.year - 1

    def bounds_ns(self, season: int) -> tuple[int, int]:
        """[start, end) of a season, UTC ns."""
        a = datetime(season, self.month, self.day, tzinfo=UTC)
        b = datetime(season + 1, self.month, self.day, tzinfo=UTC)
        return int(a.timestamp()) * 1_000_000_000, int(b.timestamp()) * 1_000_000_000

    def describe(self) -> str:
        if (self.month, self.day) == (1, 1):
            return "calendar year"
        return f"from {self.month:02d}-{self.day:02d} to the day before, a year on"


#: the default season: a calendar year
CALENDAR_YEAR = SeasonRule()
