"""Field boundaries from files: GeoJSON, GeoPackage and Shapefile (through
pyogrio/GDAL, reprojected to WGS84 with pyproj from the layer's CRS) and
ISOXML TaskData (ISO 11783-10: a ``PFD`` partfield's ``PLN`` polygons of
type 1, boundary, each ``LSG`` line string of type 1 its exterior ring and
of type 2 a hole, its ``PNT`` points' ``C`` north and ``D`` east in WGS84
degrees).

Features that are not areas, or whose geometry cannot be read, are counted
and named in the result's ``skipped``, never used; a file with no area at
all is a :class:`BoundaryFileError`.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import shapely
from shapely.geometry.base import BaseGeometry

from processing import fields as pf
from processing.errors import TlogError

#: ISO 11783-10 PolygonType 1 (partfield boundary); LineStringType 1 / 2 (polygon exterior / interior)
PLN_BOUNDARY, LSG_EXTERIOR, LSG_INTERIOR = "1", "1", "2"


class BoundaryFileError(TlogError, ValueError):
    """A boundary file that cannot be read: says which and why."""


@dataclass
class BoundaryFile:
    """What a file held: the boundary (MULTIPOLYGON WKT, WGS84), where from, what was left out and why."""

    wkt: str
    source: str
    kind: str
    polygons: int
    crs: str
    farm: str = ""
    name: str = ""
    skipped: list[str] = field(default_factory=list)


def read_boundary(path: Path) -> BoundaryFile:
    """The boundary in ``path`` (a folder or ``TASKDATA.XML``: ISOXML; else any vector file GDAL reads)."""
    p = Path(path)
    if not p.exists():
        raise BoundaryFileError(f"{p}: no such file")
    if p.is_dir():
        p = next((q for q in p.iterdir() if q.name.upper() == "TASKDATA.XML"), p / "TASKDATA.XML")
    if p.suffix.upper() == ".XML":
        return read_isoxml(p)
    return read_vector(p)


def _polygons(g: BaseGeometry) -> list[BaseGeometry]:
    if g.geom_type == "Polygon":
        return [g]
    if g.geom_type in ("MultiPolygon", "GeometryCollection"):
        return [x for part in g.geoms for x in _polygons(part)]
    return []


def read_vector(path: Path) -> BoundaryFile:
    """Every polygon of the file's first layer, reprojected to WGS84 (pyogrio, pyproj)."""
    import pyogrio
    from pyproj import CRS, Transformer

    try:
        meta, _fids, geoms, _fields = pyogrio.raw.read(path)
    except Exception as exc:  # GDAL's DataSourceError and friends
        raise BoundaryFileError(f"{path}: GDAL cannot read it as a vector file ({exc})") from None
    crs_text = meta.get("crs") or ""
    if not crs_text:
        raise BoundaryFileError(f"{path}: the layer says no coordinate reference system (a .prj, a crs member)")
    crs = CRS.from_user_input(crs_text)
    to_wgs84 = None
    if not crs.equals(CRS.from_epsg(4326), ignore_axis_order=True):
        t = Transformer.from_crs(crs, 4326, always_xy=True)

        def to_wgs84(xy: Any) -> Any:
            import numpy as np

            x, y = t.transform(xy[:, 0], xy[:, 1])
            return np.column_stack((x, y))

    polys: list[BaseGeometry] = []
    skipped: list[str] = []
    for i, wkb in enumerate(geoms):
        if wkb is None:
            skipped.append(f"feature {i}: no geometry")
            continue
        try:
            g = shapely.from_wkb(wkb)
        except Exception as exc:
            skipped.append(f"feature {i}: unreadable geometry ({exc})")
            continue
        if to_wgs84 is not None:
            g = shapely.transform(g, to_wgs84)
        found = _polygons(g)
        if not found:
            skipped.append(f"feature {i}: a {g.geom_type}, not an area")
        polys += found
    if not polys:
        raise BoundaryFileError(f"{path}: no polygon in it ({'; '.join(skipped) or 'no feature'})")
    kind = str(meta.get("driver") or path.suffix.lstrip(".")) if isinstance(meta, dict) else path.suffix
    return _result(polys, str(path), kind, crs.to_string(), skipped)


def _result(polys: list[BaseGeometry], source: str, kind: str, crs: str, skipped: list[str], farm: str = "",
            name: str = "") -> BoundaryFile:  # fmt: skip
    ok: list[BaseGeometry] = []
    for i, g in enumerate(polys):
        try:
            ok.append(pf.parse_boundary(g.wkt))
        except pf.BoundaryError as exc:
            skipped.append(f"polygon {i}: {exc}")
    if not ok:
        raise BoundaryFileError(f"{source}: no usable polygon ({'; '.join(skipped)})")
    b = pf.Boundary.from_wkt(0, pf.multipolygon_wkt(ok))
    if not (-90 <= b.lat0_deg <= 90 and -180 <= b.lon0_deg <= 180):
        raise BoundaryFileError(f"{source}: its centre ({b.lon0_deg}, {b.lat0_deg}) is not a WGS84 position")
    return BoundaryFile(pf.multipolygon_wkt(ok), source, kind, len(ok), crs, farm, name, skipped)


def _ring(lsg: ET.Element, where: str, skipped: list[str]) -> list[tuple[float, float]] | None:
    pts = []
    for k, pnt in enumerate(lsg.findall("PNT")):
        try:
            pts.append((float(pnt.attrib["D"]), float(pnt.attrib["C"])))
        except (KeyError, ValueError):
            skipped.append(f"{where} PNT {k}: no readable C (north) and D (east)")
    if len(pts) < 3:
        skipped.append(f"{where}: {len(pts)} points, a ring needs 3")
        return None
    return pts


def read_isoxml(path: Path, partfield: str | None = None) -> BoundaryFile:
    """The boundary polygons (PLN type 1) of the TaskData's partfields (``PFD``; only the one whose
    designator ``C`` or id ``A`` is ``partfield`` when given), with the farm (``FRM`` ``B``) they name."""
    try:
        root = ET.parse(path).getroot()
    except (ET.ParseError, OSError) as exc:
        raise BoundaryFileError(f"{path}: not readable XML ({exc})") from None
    if root.tag != "ISO11783_TaskData":
        raise BoundaryFileError(f"{path}: the root element is {root.tag}, not ISO11783_TaskData")
    farms = {f.attrib.get("A", ""): f.attrib.get("B", "") for f in root.findall("FRM")}
    pfds = root.findall("PFD")
    if partfield is not None:
        pfds = [p for p in pfds if partfield in (p.attrib.get("C"), p.attrib.get("A"))]
    if not pfds:
        raise BoundaryFileError(f"{path}: no partfield (PFD){f' named {partfield!r}' if partfield else ''}")
    polys: list[BaseGeometry] = []
    skipped: list[str] = []
    farm_names: list[str] = []
    names: list[str] = []
    for pfd in pfds:
        pid = pfd.attrib.get("A", "?")
        names.append(pfd.attrib.get("C", pid))
        if pfd.attrib.get("F") in farms:
            farm_names.append(farms[pfd.attrib["F"]])
        for j, pln in enumerate(pfd.findall("PLN")):
            where = f"PFD {pid} PLN {j}"
            if pln.attrib.get("A") != PLN_BOUNDARY:
                skipped.append(f"{where}: polygon type {pln.attrib.get('A')!r}, not 1 (boundary)")
                continue
            outer: list[list[tuple[float, float]]] = []
            holes: list[list[tuple[float, float]]] = []
            for k, lsg in enumerate(pln.findall("LSG")):
                kind = lsg.attrib.get("A")
                ring = _ring(lsg, f"{where} LSG {k}", skipped)
                if ring is None:
                    continue
                if kind == LSG_EXTERIOR:
                    outer.append(ring)
                elif kind == LSG_INTERIOR:
                    holes.append(ring)
                else:
                    skipped.append(f"{where} LSG {k}: line string type {kind!r}, not 1 or 2 (a polygon's ring)")
            placed: set[int] = set()
            for ring in outer:
                shell = shapely.Polygon(ring)
                # a hole belongs to the shell holding it (a point surely inside the hole: its first vertex
                # may lie on the shell)
                mine = [i for i, h in enumerate(holes) if shell.contains(shapely.Polygon(h).representative_point())]
                placed.update(mine)
                polys.append(shapely.Polygon(ring, [holes[i] for i in mine]))
            skipped.extend(f"{where}: an interior ring (LSG type 2) inside no exterior ring"
                           for i in range(len(holes)) if i not in placed)  # fmt: skip
    if not polys:
        raise BoundaryFileError(f"{path}: no boundary polygon (PLN type 1) ({'; '.join(skipped) or 'none'})")
    return _result(polys, str(path), "ISOXML", "EPSG:4326", skipped, ", ".join(dict.fromkeys(farm_names)),
                   ", ".join(names))  # fmt: skip
