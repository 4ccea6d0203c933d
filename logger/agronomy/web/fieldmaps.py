"""A field's maps for the page and its downloads: the interpolated surfaces,
micro-relief and management zones of :mod:`processing.maps`, and ``tlog
export``'s files (GeoPackage, GeoTIFF surfaces, ISOXML TaskData, variogram
pictures).

They are made from the field's recordings, not from the summary database:
the maps need every sample (the tine's position, the cleaning, the fitted
exponent), which the database does not hold. So a field's maps are made the
first time they are asked for (seconds for a session, longer for a season)
and kept while its files are unchanged (the last few fields). Every file of
the field must be at hand (``--recordings``, or the stored paths): maps made
from some of a field's recordings would be silently partial, so a missing
file makes them unavailable, saying which.
"""

from __future__ import annotations

import io
import threading
import zipfile
from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from sqlalchemy import Engine, select

from storage.summary_db import passes_t, recordings_t

from .queries import NO_FIELD
from .series import Recordings


class Unavailable(Exception):
    """The field's maps cannot be made here: says why."""


@dataclass
class Made:
    """A field's maps and what they were made from."""

    maps: Any  # processing.maps.FieldMaps
    samples: Any  # processing.maps.WorkSamples
    field_name: str
    files: list[str]
    warnings: list[str] = field(default_factory=list)


def maps_installed() -> str:
    """Empty when the maps work is importable here, else why not."""
    try:
        import logger.agronomy.samples  # noqa: F401
        import processing.maps  # noqa: F401
    except Exception as exc:  # a missing GIS library (pyproj, gstools, rasterio)
        return f"the maps cannot be made here ({exc})"
    return ""


def field_files(engine: Engine, field_id: int) -> list[tuple[str, str]]:
    """(stored path, name) of every recording of the field: the sessions of the passes placed in it (by
    where they ran, or the name typed), else the recordings made under its name (a session without passes)."""
    r, p = recordings_t.c, passes_t.c
    placed = p.field_id.is_(None) if field_id == NO_FIELD else p.field_id == field_id
    sessions = select(p.session_id).where(placed).distinct()
    q = select(r.path, r.name).where(r.session_id.in_(sessions))
    with engine.connect() as conn:
        if conn.execute(select(p.id).where(placed).limit(1)).first() is None:
            q = select(r.path, r.name).where(r.field_id.is_(None) if field_id == NO_FIELD else r.field_id == field_id)
        return [(str(a), str(n)) for a, n in conn.execute(q.order_by(r.session_id, r.file_index))]


class FieldMapsCache:
    """The last few fields' maps, keyed by the field and its files' sizes and modification times."""

    def __init__(self, recordings: Recordings, size: int = 4) -> None:
        self.recordings = recordings
        self._size = size
        self._d: OrderedDict[Any, Made] = OrderedDict()
        self._lock = threading.Lock()
        self._building: dict[int, threading.Lock] = {}

    def locate(self, engine: Engine, field_id: int) -> list[Path]:
        """The field's files, or :class:`Unavailable` naming those not found."""
        why = maps_installed()
        if why:
            raise Unavailable(why)
        rows = field_files(engine, field_id)
        if not rows:
            raise Unavailable("the database names no recording of this field")
        found = [(n, self.recordings.locate(p, n)) for p, n in rows]
        absent = [n for n, p in found if p is None]
        if absent:
            more = f" and {len(absent) - 3} more" if len(absent) > 3 else ""
            raise Unavailable(
                f"recording {', '.join(absent[:3])}{more} not found {self.recordings.where()}: "
                "a field's maps are made from all its recordings"
            )
        return [p for _n, p in found if p is not None]

    def get(self, engine: Engine, field_id: int, field_name: str) -> Made:
        """The field's maps, made now if they are not kept (or :class:`Unavailable`)."""
        paths = self.locate(engine, field_id)
        stamp = []
        for p in paths:
            st = p.stat()
            stamp.append((str(p), st.st_size, st.st_mtime_ns))
        key = (field_id, tuple(stamp))
        with self._lock:
            if key in self._d:
                self._d.move_to_end(key)
                return self._d[key]
            build = self._building.setdefault(field_id, threading.Lock())
        with build:  # one build per field at a time; a second request waits for it
            with self._lock:
                if key in self._d:
                    return self._d[key]
            made = _make(paths, field_name)
            with self._lock:
                self._d[key] = made
                while len(self._d) > self._size:
                    self._d.popitem(last=False)
        return made


def _make(paths: Sequence[Path], field_name: str) -> Made:
    from dataclasses import replace

    from logger.agronomy.export import control_of, params_from_config
    from logger.agronomy.samples import read_recordings
    from processing.errors import TlogError
    from processing.maps import MapParams, map_field

    try:
        rf = read_recordings(list(paths), MapParams().cell_m)
        control, _how = control_of(rf.metadata, rf.config)
        maps = map_field(rf.samples, replace(params_from_config(rf.config, MapParams()), control=control))
    except TlogError as exc:  # no sample in work, no position, no readable file: said by the maps
        raise Unavailable(f"the field's maps cannot be made from its recordings: {exc}") from None
    return Made(maps, rf.samples, field_name or rf.metadata.get("field", "") or "field", [p.name for p in paths],
                list(rf.warnings))  # fmt: skip


# --- what the page draws: a surface or the zones as grid squares --------------------------------------

#: page layer -> the surface of processing.maps ("zones": the management zones)
SURFACE_OF = {
    "soil-resistance": "soil_resistance",
    "depth": "depth",
    "altitude": "relative_elevation",
    "micro-relief": "micro_relief",
    "roughness": "roughness",
    "zones": "zones",
}


def squares(made: Made, layer: str) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """Grid squares (lon/lat rings) of the nodes holding a value, the value and its standard error (or the
    zone), and what to say about them."""
    from processing.maps.projection import from_utm

    maps = made.maps
    name = SURFACE_OF[layer]
    grid = maps.grid
    if name == "zones":
        if maps.zones is None:
            raise Unavailable("no zones for this field (a layer they are made of is missing)")
        values = np.asarray(maps.zones.labels, dtype=np.float64).reshape(grid.ny, grid.nx)
        values = np.where(values > 0, values, np.nan)
        stderr = np.full(values.shape, np.nan)
        z = maps.zones
        about: dict[str, Any] = {
            "method": z.describe(),
            "zones": [{"zone": s.zone, "area_ha": s.area_ha, "mean": s.mean, "sd": s.sd} for s in z.stats],
        }
        unit = ""
    else:
        s = maps.surfaces.get(name)
        if s is None:
            raise Unavailable(f"no {name.replace('_', ' ')} surface for this field (no value to interpolate)")
        values = np.asarray(s.values, dtype=np.float64).reshape(grid.ny, grid.nx)
        stderr = np.asarray(s.stderr, dtype=np.float64).reshape(grid.ny, grid.nx)
        about = {"method": s.describe(), "stderr_kind": s.stderr_kind}
        unit = s.unit
    rows, cols = np.nonzero(np.isfinite(values))
    c = grid.cell_m
    x0 = grid.x0_m + cols * c
    y0 = grid.y0_m - rows * c
    xs = np.stack([x0, x0 + c, x0 + c, x0, x0], axis=1)
    ys = np.stack([y0 - c, y0 - c, y0, y0, y0 - c], axis=1)  # counter-clockwise from the south-west corner
    lat, lon = from_utm(xs.ravel(), ys.ravel(), grid.epsg)
    out = {
        "lon": lon.reshape(xs.shape),
        "lat": lat.reshape(xs.shape),
        "value": values[rows, cols],
        "stderr": stderr[rows, cols],
    }
    about.update(grid_m=c, epsg=grid.epsg, unit=unit, surface=name, provenance=maps.provenance(),
                 files=made.files, warnings=made.warnings)  # fmt: skip
    return out, about


# --- downloads -----------------------------------------------------------------------------------------


def _zip(folder: Path, prefix: str) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
        for p in sorted(folder.rglob("*")):
            if p.is_file():
                z.write(p, f"{prefix}/{p.relative_to(folder).as_posix()}")
    return buf.getvalue()


def render_field_export(kind: str, made: Made, tmp: Path) -> bytes:
    """One of ``tlog export``'s files of the field, as bytes (a folder's files zipped)."""
    from logger.agronomy.exports import write_geopackage, write_geotiffs, write_taskdata, write_variogram_png

    maps = made.maps
    if kind == "gpkg":
        p = tmp / "maps.gpkg"
        write_geopackage(maps, p)
        return p.read_bytes()
    if kind == "geotiff":
        write_geotiffs(maps, tmp / "surfaces")
        return _zip(tmp / "surfaces", "surfaces")
    if kind == "isoxml":
        write_taskdata(made.samples, maps, tmp / "TASKDATA", field_name=made.field_name)
        return _zip(tmp / "TASKDATA", "TASKDATA")
    if kind == "variograms":
        for name, s in maps.surfaces.items():
            write_variogram_png(s, tmp / "variograms" / f"{name}.png")
        return _zip(tmp / "variograms", "variograms")
    raise ValueError(f"no field export {kind!r}")
