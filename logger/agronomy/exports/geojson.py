"""GeoJSON maps: WGS84 polygons (RFC 7946, counter-clockwise rings) with every
cell value as a property; GDAL and QGIS read them."""

from __future__ import annotations

import json
import os
from typing import Any

import numpy as np

from logger.agronomy.maps import (
    MapData,
    centre,
    clean_value,
    corners,
)
from processing.geo import to_wgs84


def _json_column(a: np.ndarray, decimals: int | None) -> list[str]:
    """A column as JSON literals (null for NaN), column-wise."""
    if a.dtype.kind in "iub":
        return json.dumps(a.astype(np.int64).tolist())[1:-1].split(", ") if a.size else []
    if a.dtype.kind == "f":
        v = np.round(a, decimals) if decimals is not None else a
        if not v.size:
            return []
        # json's own float formatting, in C, over the whole column at once
        return json.dumps(v.tolist()).replace("NaN", "null").replace("Infinity", "null")[1:-1].split(", ")
    return [json.dumps(clean_value(x)) for x in a.tolist()]


#: decimals kept in the GeoJSON properties (the measurements' own resolution and then some)
_DECIMALS = {"lat0_deg": 8, "lon0_deg": 8, "lat1_deg": 8, "lon1_deg": 8, "alt_m": 3}


def write_geojson(d: MapData, path: str | os.PathLike[str], extra: dict[int, dict[str, Any]] | None = None) -> int:
    """Cells as WGS84 polygons, every value a property (plus ``value``, the layer's); returns the count."""
    n = len(d)
    lines: list[str] = []
    if n:
        lat_c, lon_c = centre(d)
        xs, ys = corners(d, lat_c, lon_c)
        lat, lon = to_wgs84(xs, ys, lat_c, lon_c)
        lat_s, lon_s = np.round(lat, 8).tolist(), np.round(lon, 8).tolist()
        names = list(d.columns)
        cols = [_json_column(d.columns[k], _DECIMALS.get(k, 4)) for k in names]
        value = _json_column(d.values.astype(np.float64), 4)
        extra = extra or {}
        pids = d.columns["pass_id"].tolist()
        extra_s = {pid: "".join(f",{json.dumps(k)}:{json.dumps(v)}" for k, v in e.items()) for pid, e in extra.items()}
        head = ",".join(f'"{k}":%s' for k in names)
        tmpl = (
            '{"type":"Feature","geometry":{"type":"Polygon","coordinates":[[[%s,%s],[%s,%s],[%s,%s],[%s,%s],[%s,%s]]]},'
            '"properties":{' + head + "%s" + f',"layer":{json.dumps(d.layer)},"value":%s' + "}}"
        )
        ring = [
            (lo[0], la[0], lo[1], la[1], lo[2], la[2], lo[3], la[3], lo[0], la[0])
            for lo, la in zip(lon_s, lat_s, strict=True)
        ]
        ex = [extra_s.get(int(p), "") for p in pids]
        # one %-format per feature over columns already turned into JSON text
        rows = zip(ring, zip(*cols, strict=True), ex, value, strict=True)
        lines = [tmpl % (*g, *props, e, v) for g, props, e, v in rows]
    with open(path, "w", encoding="utf-8") as fh:
        fh.write('{"type":"FeatureCollection","name":"tlog_cells",')
        fh.write('"crs":{"type":"name","properties":{"name":"urn:ogc:def:crs:OGC:1.3:CRS84"}},"features":[\n')
        fh.write(",\n".join(lines))
        fh.write("\n]}\n")
    return n
