"""GeoPackage of a field's maps (GDAL through pyogrio), on the field's UTM grid:

- ``cells``: each cell as the rectangle the implement worked (the tine's
  segment over the cell, the implement's width), every cell column
  (the index in its four units, depth, draught, confidence...) as attributes;
- ``surface_points``: every grid node of the worked area as a point with each
  surface's value and standard error, and its zone;
- ``zones``: one multipolygon per management zone with each layer's mean and
  standard deviation;
- ``provenance``: a table of (key, value) rows: the cleaning and its counts,
  the exponent and where it came from, each surface's method and variogram.

The same provenance is each layer's GDAL metadata.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from logger.agronomy.exports import _wkb
from processing.maps import FieldMaps


def _fields(cols: dict[str, np.ndarray]) -> tuple[list[np.ndarray], list[str]]:
    data, names = [], []
    for k, v in cols.items():
        a = np.asarray(v)
        if a.dtype.kind in "US":
            a = a.astype(object)
        elif a.dtype.kind == "b":
            a = a.astype(np.int32)
        data.append(a)
        names.append(k)
    return data, names


def cell_rectangles(maps: FieldMaps) -> tuple[np.ndarray, np.ndarray]:
    """Corner coordinates (n, 4) of each cell's rectangle (UTM metres)."""
    c = maps.cells
    e0, n0, e1, n1 = c["e0_m"], c["n0_m"], c["e1_m"], c["n1_m"]
    de, dn = e1 - e0, n1 - n0
    ln = np.hypot(de, dn)
    short = ~(ln > 1e-3)
    ue = np.where(short, 1.0, de / np.where(short, 1.0, ln))
    un = np.where(short, 0.0, dn / np.where(short, 1.0, ln))
    half_len = np.where(short, maps.params.cell_m / 2, 0.0)
    e0, e1 = e0 - ue * half_len, e1 + ue * half_len
    n0, n1 = n0 - un * half_len, n1 + un * half_len
    w = maps.params.width_m / 2
    ox, oy = -un * w, ue * w
    xs = np.stack([e0 - ox, e1 - ox, e1 + ox, e0 + ox], axis=1)
    ys = np.stack([n0 - oy, n1 - oy, n1 + oy, n0 + oy], axis=1)
    return xs, ys


def write_geopackage(maps: FieldMaps, path: str | Path) -> dict[str, int]:
    """Write the GeoPackage (replacing a file of that name); features per layer."""
    from pyogrio.raw import write

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if path.exists():
        path.unlink()
    crs = f"EPSG:{maps.epsg}"
    meta = maps.provenance()
    counts: dict[str, int] = {}
    placed = np.isfinite(maps.cells["e0_m"]) & np.isfinite(maps.cells["e1_m"])
    cols = {k: np.asarray(v)[placed] for k, v in maps.cells.items()}
    cols["exponent"] = np.full(int(placed.sum()), maps.exponent.exponent)
    cols["exponent_source"] = np.full(int(placed.sum()), maps.exponent.source, dtype=object)
    sub = FieldMaps(maps.epsg, maps.params, maps.exponent, maps.cleaning, cols, maps.grid, maps.plane)
    xs, ys = cell_rectangles(sub)
    data, names = _fields(cols)
    write(str(path), _wkb.quads(xs, ys), data, names, layer="cells", driver="GPKG", geometry_type="Polygon",
          crs=crs, layer_metadata=meta)  # fmt: skip
    counts["cells"] = int(placed.sum())
    if maps.surfaces:
        gx, gy = maps.grid.centres()
        has = np.zeros(gx.shape, dtype=bool)
        for s in maps.surfaces.values():
            has |= np.isfinite(s.values)
        pts: dict[str, np.ndarray] = {}
        for name, s in maps.surfaces.items():
            pts[name] = s.values[has]
            pts[f"{name}_se"] = s.stderr[has]
        if maps.zones is not None:
            pts["zone"] = maps.zones.labels[has].astype(np.int32)
        data, names = _fields(pts)
        write(str(path), _wkb.points(gx[has], gy[has]), data, names, layer="surface_points", driver="GPKG",
              geometry_type="Point", crs=crs, append=True, layer_metadata=meta)  # fmt: skip
        counts["surface_points"] = int(has.sum())
    if maps.zones is not None:
        geoms, zcols = _zone_polygons(maps)
        data, names = _fields(zcols)
        write(str(path), geoms, data, names, layer="zones", driver="GPKG", geometry_type="MultiPolygon", crs=crs,
              append=True, layer_metadata=meta)  # fmt: skip
        counts["zones"] = int(geoms.size)
    keys = np.asarray(list(meta), dtype=object)
    vals = np.asarray([meta[k] for k in keys], dtype=object)
    write(str(path), None, [keys, vals], ["key", "value"], layer="provenance", driver="GPKG", append=True)
    counts["provenance"] = int(keys.size)
    return counts


def _zone_polygons(maps: FieldMaps) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    from rasterio.features import shapes
    from rasterio.transform import from_origin

    assert maps.zones is not None
    g = maps.grid
    labels = maps.zones.labels.astype(np.uint8)
    tr = from_origin(g.x0_m, g.y0_m, g.cell_m, g.cell_m)
    polys: dict[int, list[list[list[list[float]]]]] = {}
    for geom, value in shapes(labels, mask=labels > 0, transform=tr):
        polys.setdefault(int(value), []).append(geom["coordinates"])
    zs = sorted(polys)
    cols: dict[str, np.ndarray] = {"zone": np.asarray(zs, dtype=np.int32)}
    by_zone = {st.zone: st for st in maps.zones.stats}
    cols["area_ha"] = np.asarray([by_zone[z].area_ha for z in zs])
    for layer in maps.zones.layers:
        cols[f"{layer}_mean"] = np.asarray([by_zone[z].mean[layer] for z in zs])
        cols[f"{layer}_sd"] = np.asarray([by_zone[z].sd.get(layer, math.nan) for z in zs])
    geoms = np.empty(len(zs), dtype=object)
    geoms[:] = [_wkb.multipolygon(polys[z]) for z in zs]
    return geoms, cols
