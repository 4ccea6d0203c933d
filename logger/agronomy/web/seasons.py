"""A field's two seasons compared for the page: each season's cells (their
midpoints, in the field's UTM zone) kriged onto one grid clipped to the
boundary (:mod:`processing.maps.seasons`), as GeoJSON squares with B - A,
both seasons' values and standard errors, the combined error and whether the
difference is larger than ``z`` times it (only those the page colours)."""

from __future__ import annotations

from typing import Any

import numpy as np
from sqlalchemy import Engine

from processing import fields as pf

from . import geojson, queries


def season_cells(engine: Engine, field_id: int, column: str, rule: pf.SeasonRule, season: int,
                 boundary: str) -> dict[str, np.ndarray]:  # fmt: skip
    """The field's cells of one season (midpoint lat/lon and value), inside the boundary when there is one."""
    since, until = rule.bounds_ns(season)
    c = queries.cells(engine, [column], field_id=field_id, since_ns=since, until_ns=until, extra=())
    ok = geojson.placed(c) & np.isfinite(c[column])
    lat = (c["lat0_deg"][ok] + c["lat1_deg"][ok]) / 2
    lon = (c["lon0_deg"][ok] + c["lon1_deg"][ok]) / 2
    v = c[column][ok].astype(np.float64)
    if boundary and lat.size:
        keep = pf.inside(boundary, lat, lon)
        lat, lon, v = lat[keep], lon[keep], v[keep]
    return {"lat": lat, "lon": lon, "value": v}


def difference(engine: Engine, field_id: int, column: str, unit: str, rule: pf.SeasonRule, a: int, b: int,
               grid_m: float, z: float) -> tuple[dict[str, np.ndarray], dict[str, Any]]:  # fmt: skip
    """(squares' columns, what to say about them) of season B - A; ValueError saying why when it cannot be made."""
    from processing.maps.projection import from_utm, to_utm, utm_epsg
    from processing.maps.seasons import season_difference

    boundary = queries.boundary_of(engine, field_id)
    ca = season_cells(engine, field_id, column, rule, a, boundary)
    cb = season_cells(engine, field_id, column, rule, b, boundary)
    for s, c in ((a, ca), (b, cb)):
        if c["value"].size < 2:
            raise ValueError(f"season {s} has {c['value'].size} cell(s) with a value in this field")
    epsg = utm_epsg(float(np.mean(ca["lat"])), float(np.mean(ca["lon"])))
    xa, ya = to_utm(ca["lat"], ca["lon"], epsg)
    xb, yb = to_utm(cb["lat"], cb["lon"], epsg)
    clip = None
    if boundary:
        def clip(x: np.ndarray, y: np.ndarray) -> np.ndarray:
            la, lo = from_utm(x, y, epsg)
            return pf.inside(boundary, la, lo)

    d = season_difference((xa, ya, ca["value"]), (xb, yb, cb["value"]), epsg, column, unit, grid_m, clip, z)
    grid = d.grid
    rows, cols_ = np.nonzero(np.isfinite(d.difference))
    cm = grid.cell_m
    x0 = grid.x0_m + cols_ * cm
    y0 = grid.y0_m - rows * cm
    xs = np.stack([x0, x0 + cm, x0 + cm, x0, x0], axis=1)
    ys = np.stack([y0 - cm, y0 - cm, y0, y0, y0 - cm], axis=1)
    lat, lon = from_utm(xs.ravel(), ys.ravel(), grid.epsg)
    sig = d.significant[rows, cols_]
    out = {
        "lon": lon.reshape(xs.shape), "lat": lat.reshape(xs.shape),
        "diff": d.difference[rows, cols_], "stderr": d.stderr[rows, cols_],
        "a": d.a.values[rows, cols_], "b": d.b.values[rows, cols_],
        "stderr_a": d.a.stderr[rows, cols_], "stderr_b": d.b.stderr[rows, cols_],
        "significant": sig.astype(np.int64),
    }  # fmt: skip
    n = int(rows.size)
    shown = out["diff"][sig]
    about: dict[str, Any] = {
        "grid_m": cm, "epsg": grid.epsg, "z": z, "nodes": n, "significant_nodes": int(sig.sum()),
        "significant_share": float(sig.mean()) if n else 0.0,
        "mean_diff": float(np.mean(out["diff"])) if n else None,
        "mean_significant_diff": float(np.mean(shown)) if shown.size else None,
        "cells_a": int(ca["value"].size), "cells_b": int(cb["value"].size), "clipped": bool(boundary),
        "method_a": d.a.describe(), "method_b": d.b.describe(), "stderr_kind_a": d.a.stderr_kind,
        "stderr_kind_b": d.b.stderr_kind, "season_rule": rule.describe(),
    }  # fmt: skip
    return out, about


def collection(cols: dict[str, np.ndarray], members: dict[str, Any]) -> str:
    """The squares as GeoJSON (the colour range from the significant differences only)."""
    if not cols or not cols["diff"].size:
        return geojson.features([], {}, {**members, "range": None})
    sig = cols["significant"].astype(bool)
    rng = geojson.value_range(cols["diff"][sig], True) if sig.any() else None
    names = ("diff", "stderr", "a", "b", "stderr_a", "stderr_b")
    props = {k: geojson._json_col(cols[k], 4) for k in names}
    props["significant"] = ["true" if s else "false" for s in sig.tolist()]
    return geojson.features(geojson._rings(cols["lon"], cols["lat"]), props,
                            {**members, "range": list(rng) if rng else None})  # fmt: skip
