"""GeoTIFF surfaces (rasterio): one file per surface, band 1 the value and
band 2 its standard error (float32, NaN outside the worked area), on the
field's UTM grid; ``zones.tif`` holds the zone of each node (uint8, 0 none).
The provenance (cleaning, exponent, method and variogram) is in each file's
GDAL tags, with the unit and method of its own surface."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from processing.maps import FieldMaps


def write_geotiffs(maps: FieldMaps, folder: str | Path) -> list[Path]:
    """Write ``<surface>.tif`` for every surface and ``zones.tif``; the paths written."""
    import rasterio
    from rasterio.crs import CRS
    from rasterio.transform import from_origin

    out = Path(folder)
    out.mkdir(parents=True, exist_ok=True)
    g = maps.grid
    profile = {
        "driver": "GTiff",
        "height": g.ny,
        "width": g.nx,
        "crs": CRS.from_epsg(maps.epsg),
        "transform": from_origin(g.x0_m, g.y0_m, g.cell_m, g.cell_m),
        "compress": "deflate",
        "tiled": True,
        "blockxsize": 256,
        "blockysize": 256,
    }
    meta = maps.provenance()
    written = []
    for name, s in maps.surfaces.items():
        path = out / f"{name}.tif"
        with rasterio.open(path, "w", count=2, dtype="float32", nodata=np.nan, **profile) as dst:
            dst.write(s.values.astype(np.float32), 1)
            dst.write(s.stderr.astype(np.float32), 2)
            dst.set_band_description(1, f"{name} ({s.unit})")
            dst.set_band_description(2, f"{name} standard error ({s.unit}): {s.stderr_kind}")
            dst.update_tags(**meta, surface=name, unit=s.unit, method=s.method, stderr_kind=s.stderr_kind,
                            variogram=s.variogram.describe())  # fmt: skip
        written.append(path)
    if maps.zones is not None:
        path = out / "zones.tif"
        with rasterio.open(path, "w", count=1, dtype="uint8", nodata=0, **profile) as dst:
            dst.write(maps.zones.labels.astype(np.uint8), 1)
            dst.set_band_description(1, "management zone (1 = lowest first layer)")
            dst.update_tags(**meta)
        written.append(path)
    return written
