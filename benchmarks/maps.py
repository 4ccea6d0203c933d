"""Maps benchmarks: surfaces and zones for 100 ha, and each export for a season.

    .venv/bin/python benchmarks/maps.py [--json] [--quick]

The field: 1,000 passes of 300 m, 3.3 m apart (99 ha: a season of
sub-soiling), driven as a serpentine at 1.4 m/s with work samples at 2 Hz
(430,000 samples), soil resistance varying smoothly with compacted patches,
depth varying pass to pass, a sloping undulating surface. Cut into 5 m
cells at the tine: about 60,000 cells; surfaces on the 2 m grid: about
250,000 nodes. --quick takes 250 passes (25 ha).

Figures:
- cells_season_s: samples to cells (UTM, heading, tine positions, cleaning,
  exponent fit, index, cells with confidence): map_field without surfaces.
- surfaces_zones_99ha_s: every surface (soil resistance, depth, micro-relief
  with relative elevation, roughness: variogram, kriging or IDW, standard
  error) and the zones, for the field's 5 m cells. Target <= 10 s (for
  100 ha; --quick's 25 ha is held to a quarter of it). surfaces_zones_99ha_cpu_s:
  the CPU time of it (both threads), which a machine shared with other work
  does not inflate.
- export_gpkg_s, export_geotiff_s, export_variograms_png_s, export_isoxml_s:
  each export of the season (ISOXML at one record a second: about 215,000
  records). For information (no target in the issue).
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np
from _common import parse, report

from logger.agronomy.exports import write_geopackage, write_geotiffs, write_taskdata, write_variogram_png
from processing.geo import to_wgs84
from processing.maps import WorkSamples, map_field
from processing.maps.field import add_surfaces


def season(passes: int, length_m: float = 300.0, rate_hz: float = 2.0, seed: int = 1) -> WorkSamples:
    """A serpentine of north-south passes over a synthetic soil (tine track), with the antenna 2.8 m ahead."""
    rng = np.random.default_rng(seed)
    v = 1.4
    per = int(length_m / v * rate_hz)
    s = np.arange(per) * v / rate_hz
    i = np.repeat(np.arange(passes), per)
    north = i % 2 == 0
    y = np.where(north, np.tile(s, passes), length_m - np.tile(s, passes))
    x = i * 3.3 + rng.normal(0, 0.01, i.size)
    heading = np.where(north, 0.0, 180.0)
    ay = y + np.where(north, 2.8, -2.8)
    n = i.size
    patches = rng.uniform([0, 0], [passes * 3.3, length_m], (int(passes * 3.3 * length_m / 2e4), 2))
    soil = 1.0 + 0.1 * np.sin(x / 60.0) * np.cos(y / 45.0)
    for px, py in patches:
        d2 = (x - px) ** 2 + (y - py) ** 2
        soil += 0.2 * np.exp(-d2 / 72.0)
    depth = 350.0 + 40.0 * np.sin(x / 90.0) * np.cos(y / 70.0) + rng.normal(0, 12.0, n)
    draught = soil * 36.0 * (depth / 400.0) ** 2.7 * rng.lognormal(0, 0.05, n)
    lat, lon = to_wgs84(x, ay, 52.07, -0.63)
    t = np.arange(n) / rate_hz + i * 60.0  # a minute's headland turn between passes
    tt = t - t[0]
    alt = 95.0 + 0.008 * ay + 0.04 * np.sin(x / 6.0) + 3.1 + rng.normal(0, 0.005, n)
    return WorkSamples(
        t_ns=(1_780_000_000 * 10**9 + tt * 1e9).astype(np.int64),
        pass_id=i,
        lat_deg=lat,
        lon_deg=lon,
        alt_m=alt,
        fix_quality=np.full(n, 4),
        speed_m_s=v + rng.normal(0, 0.02, n),
        draught_kn=draught,
        depth_mm=depth,
        depth_from_wheel=np.ones(n, dtype=bool),
        faulted=np.zeros(n, dtype=bool),
        pitch_deg=rng.normal(0, 0.4, n),
        fah_mm=940 + (2.0 + np.sin(x / 50.0)) * np.sin(tt * 9.0) + rng.normal(0, 0.3, n),
        rah_mm=704 + (2.0 + np.sin(x / 50.0)) * np.sin(tt * 7.0) + rng.normal(0, 0.3, n),
        heading_deg=heading,
        fuel_l_h=np.full(n, 22.0),
    )


def main() -> None:
    args = parse(__doc__ or "")
    passes = 250 if args.quick else 1000
    samples = season(passes)
    t = time.perf_counter()
    maps = map_field(samples, surfaces=False)
    cells_s = time.perf_counter() - t
    t, cpu = time.perf_counter(), time.process_time()
    add_surfaces(maps)
    surf_s, surf_cpu_s = time.perf_counter() - t, time.process_time() - cpu
    ha = passes * 3.3 * 300.0 / 1e4
    rows = [
        (f"cells_season_s ({len(samples)} samples, {len(maps.cells['pass_id'])} cells)", cells_s, "-", "info"),
        (
            f"surfaces_zones_{ha:.0f}ha_s ({maps.grid.nx * maps.grid.ny} nodes)",
            surf_s,
            "<= 10 s (100 ha)",
            "ok" if surf_s <= 10.0 * ha / 99.0 else "MISSED",
        ),
        (f"surfaces_zones_{ha:.0f}ha_cpu_s (both cores' CPU time)", surf_cpu_s, "-", "info"),
    ]
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        t = time.perf_counter()
        write_geopackage(maps, d / "season.gpkg")
        rows.append(("export_gpkg_s", time.perf_counter() - t, "-", "info"))
        t = time.perf_counter()
        write_geotiffs(maps, d / "tif")
        rows.append(("export_geotiff_s", time.perf_counter() - t, "-", "info"))
        t = time.perf_counter()
        for name, s in maps.surfaces.items():
            write_variogram_png(s, d / f"{name}.png")
        rows.append(("export_variograms_png_s", time.perf_counter() - t, "-", "info"))
        t = time.perf_counter()
        info = write_taskdata(samples, maps, d / "TASKDATA", period_s=1.0)
        rows.append((f"export_isoxml_s ({info['records']} records)", time.perf_counter() - t, "-", "info"))
    methods = ", ".join(f"{k} {v.method}" for k, v in maps.surfaces.items())
    if args.json:
        report("", [(r[0].split(" ")[0], r[1], r[2], r[3]) for r in rows], True)
    else:
        report(f"maps: {passes} passes, {ha:.0f} ha; {methods}", rows, False)


if __name__ == "__main__":
    main()
