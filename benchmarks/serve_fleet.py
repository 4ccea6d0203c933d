"""`tlog serve --fleet`'s figures (run through ``benchmarks/serve.py --fleet``): the office database of 50
tractors x a season in PostgreSQL/PostGIS, made in SQL (generate_series; the geometry set-wise, the
triggers off while it is filled), served by `tlog serve` in its own process and asked over HTTP.

The fleet: 50 tractors, each working five fields of its own (250 fields, each a boundary around 30 lines
of 665 m: 7 ha), every field worked in the 2026 season and again in 2027 (so that it has two seasons to
compare): 15,000 passes of 133 cells of 5 m (2 million cells), ANALYZEd. Figures:

- fleet_pass_list_p50_ms / _p99_ms: GET /api/v1/passes (the page's first 100, sorted by start, with the
  total). Target p99 <= 50 ms.
- fleet_pass_list_tractor_p99_ms: the same filtered to one tractor (?tractor=).
- fleet_layer_p50_ms / _p99_ms: GET /api/v1/fields/{id}/layers/soil-resistance for one season (a field's
  4,000 cells, clipped to its boundary, as gzip GeoJSON). Target p99 <= 300 ms.
- fleet_season_difference_ms: GET /api/v1/fields/{id}/seasons/difference?a=2026&b=2027 (both seasons'
  cells kriged on the 5 m grid inside the boundary; the median of those after the server's first, which
  also imports GSTools and SciPy's optimiser: fleet_season_difference_first_ms). Target <= 2 s.
- the EXPLAIN plans of the spatial queries (a field's cells and passes by its boundary), which use the
  GiST indexes ix_cell_geom, ix_pass_geom and ix_field_geom.

--quick: 5 tractors x 2 fields (600 passes, 80,000 cells), fewer requests.
"""

from __future__ import annotations

import time
from typing import Any

CELL_M, WIDTH_M = 5.0, 3.3
LAT0, LON0 = 52.0, -0.6
#: m per degree of latitude, and of longitude at LAT0
M_LAT = 111_195.0
M_LON = M_LAT * 0.6156615


def fill(url: str, tractors: int, fields_per_tractor: int, lines: int, cells_per_pass: int) -> dict[str, Any]:
    """Make the office database at ``url`` and fill it: ``tractors`` x ``fields_per_tractor`` fields, each
    worked in 2026 and again in 2027 by ``lines`` passes of ``cells_per_pass`` cells; what it holds."""
    from sqlalchemy import text

    from storage import fleet_db

    engine = fleet_db.open_office_db(url)
    length = cells_per_pass * CELL_M
    s26, s27 = 1_780_293_600 * 10**9, 1_811_829_600 * 10**9  # 2026-06-01, 2027-06-01 06:00 UTC
    t0 = time.perf_counter()
    nf = tractors * fields_per_tractor
    p = {"nt": tractors, "nf": nf, "nl": lines, "ncp": cells_per_pass, "len": length, "w": WIDTH_M, "cm": CELL_M,
         "lat0": LAT0, "lon0": LON0, "mlat": M_LAT, "mlon": M_LON, "s26": s26, "s27": s27}  # fmt: skip
    # field g (0..nf-1): 0.01 deg (1.1 km) north of g-1, worked by tractor g % nt on day g / nt of each season;
    # pass i: field g = i % nf, j = i / nf: season j / nl (0: 2026), line j % nl
    with engine.begin() as c:
        c.execute(text("ALTER TABLE pass DISABLE TRIGGER USER"))
        c.execute(text("ALTER TABLE cell DISABLE TRIGGER USER"))
        for ix in ("ix_cell_geom", "ix_cell_pass", "ix_cell_tractor"):
            c.execute(text(f"DROP INDEX IF EXISTS {ix}"))
        c.execute(text("""
            INSERT INTO field (id, name, farm, boundary_wkt, boundary_area_ha, boundary_source)
            SELECT g + 1, 'field-' || g, 'bench', format('MULTIPOLYGON(((%s %s,%s %s,%s %s,%s %s,%s %s)))',
                   x0, y0, x1, y0, x1, y1, x0, y1, x0, y0), (:len + 20) * (:nl * :w + 10) / 10000.0, 'bench'
            FROM (SELECT g, :lon0 - 10 / :mlon AS x0, :lon0 + (:len + 10) / :mlon AS x1,
                         :lat0 + 0.01 * g - (:w / 2 + 5) / :mlat AS y0,
                         :lat0 + 0.01 * g + ((:nl - 0.5) * :w + 5) / :mlat AS y1
                  FROM generate_series(0, :nf - 1) g) b"""), p)
        c.execute(text("""
            INSERT INTO recording (id, path, name, session_id, file_index, tractor, implement, operator, field_id,
                                   source, config_identity, start_ns, end_ns)
            SELECT r + 1, '/fleet/' || r || '.mcap', r || '.mcap', 'session-' || r, 0, 't' || (r % :nt), 'tine',
                   '', NULL, 'bench', '', CASE WHEN r < :nt THEN :s26 ELSE :s27 END, NULL
            FROM generate_series(0, 2 * :nt - 1) r"""), p)
        c.execute(text("""
            INSERT INTO pass (id, session_id, recording_id, end_recording_id, field_id, tractor, number,
                t_start_ns, t_end_ns, duration_s, distance_m, area_ha, speed_mean_m_s, start_lat_deg, start_lon_deg,
                end_lat_deg, end_lon_deg, gnss_fixes, work_mode, set_depth_mm, faults, fault_names, samples_missing,
                samples, steady_samples, ended_by, track_wkt, soil_resistance_kn, fx_kn_mean, depth_mm_mean,
                cell_m, field_share, geom)
            SELECT i + 1, 'session-' || r, r + 1, r + 1, g + 1, 't' || (g % :nt), i / :nt + 1,
                   t, t + 480 * 10^9::bigint, 480, :len, :len * :w / 10000, :len / 480.0, la, :lon0, la,
                   :lon0 + :len / :mlon, 4800, 'depth', 350, 0, '', 0, 24000, 20000, 'raised',
                   format('LINESTRING(%s %s,%s %s)', :lon0, la, :lon0 + :len / :mlon, la), 40 + random() * 5,
                   35, 350, :cm, 1.0,
                   ST_SetSRID(ST_MakeLine(ST_MakePoint(:lon0, la), ST_MakePoint(:lon0 + :len / :mlon, la)), 4326)
            FROM (SELECT i, g, season * :nt + g % :nt AS r,
                         CASE WHEN season = 0 THEN :s26 ELSE :s27 END + (g / :nt) * 86400 * 10^9::bigint
                           + l * 600 * 10^9::bigint AS t,
                         :lat0 + 0.01 * g + l * :w / :mlat AS la
                  FROM (SELECT i, i % :nf AS g, (i / :nf) / :nl AS season, (i / :nf) % :nl AS l
                        FROM generate_series(0, 2 * :nf * :nl - 1) i) q) s"""), p)
        # soil resistance: a smooth pattern, noise, and in 2027 8 kN more in cells 40-60 of the middle lines
        c.execute(text("""
            INSERT INTO cell (pass_id, cell_index, t_start_ns, t_end_ns, along_m, length_m, lat0_deg, lon0_deg,
                lat1_deg, lon1_deg, alt_m, draught_kn, depth_mm, soil_resistance_kn, samples, kept_samples,
                fix_quality, faults_seen, depth_source, confidence, tractor, geom)
            SELECT p.id, j, p.t_start_ns + j * 3 * 10^9::bigint, p.t_start_ns + (j + 1) * 3 * 10^9::bigint,
                   j * :cm, :cm, p.start_lat_deg, :lon0 + j * :cm / :mlon, p.start_lat_deg,
                   :lon0 + (j + 1) * :cm / :mlon, 95, 40, 350,
                   40 + 4 * sin(j / 9.0) * cos(p.start_lat_deg * :mlat / 25.0) + random() * 2
                     + CASE WHEN p.t_start_ns >= :s27 AND j BETWEEN 40 AND 60
                            AND (p.start_lat_deg * :mlat)::bigint % (:nl * :w)::bigint > :nl * :w / 3 THEN 8 ELSE 0 END,
                   150, 150, 4, 0, 'wheel', 'high', p.tractor,
                   ST_MakeEnvelope(:lon0 + j * :cm / :mlon, p.start_lat_deg - :w / 2 / :mlat,
                                   :lon0 + (j + 1) * :cm / :mlon, p.start_lat_deg + :w / 2 / :mlat, 4326)
            FROM pass p, generate_series(0, :ncp - 1) j ORDER BY p.id, j"""), p)  # a pass's cells together
        c.execute(text("CREATE INDEX ix_cell_pass ON cell (pass_id, cell_index)"))
        c.execute(text("CREATE INDEX ix_cell_tractor ON cell (tractor, pass_id)"))
        c.execute(text("CREATE INDEX ix_cell_geom ON cell USING GIST (geom)"))
        c.execute(text("UPDATE field SET boundary_wkt = boundary_wkt"))  # field.geom by its trigger
        c.execute(text("ALTER TABLE pass ENABLE TRIGGER USER"))
        c.execute(text("ALTER TABLE cell ENABLE TRIGGER USER"))
        for t in ("field", "recording", "pass", "cell"):
            c.execute(text(f"SELECT setval(pg_get_serial_sequence('{t}', 'id'), (SELECT max(id) FROM {t}))"))
        c.execute(text("INSERT INTO fleet_tractor (tractor, first_seen_ns, last_seen_ns, link) "
                       "SELECT 't' || k, :s26, :s27, 'up' FROM generate_series(0, :nt - 1) k"), p)  # fmt: skip
    with engine.connect() as c:
        c = c.execution_options(isolation_level="AUTOCOMMIT")
        c.execute(text("VACUUM ANALYZE"))
        n = c.execute(text("SELECT (SELECT count(*) FROM pass), (SELECT count(*) FROM cell)")).one()
    engine.dispose()
    return {"passes": int(n[0]), "cells": int(n[1]), "fields": nf, "fill_s": time.perf_counter() - t0}


PLANS = {
    "a field's cells by its boundary (ix_cell_geom)":
        "SELECT count(*) FROM cell c JOIN field f ON ST_Intersects(c.geom, f.geom) WHERE f.id = 3",
    "a field's passes by its boundary (ix_pass_geom)":
        "SELECT p.id FROM pass p JOIN field f ON ST_Intersects(p.geom, f.geom) WHERE f.id = 3",
    "the field a point lies in (ix_field_geom)":
        "SELECT id FROM field WHERE ST_Intersects(geom, ST_SetSRID(ST_MakePoint(-0.5995, 52.0201), 4326))",
}  # fmt: skip


def plans(url: str) -> dict[str, str]:
    """EXPLAIN ANALYZE of the spatial queries."""
    from sqlalchemy import create_engine, text

    engine = create_engine(url)
    out = {}
    with engine.connect() as c:
        for k, q in PLANS.items():
            out[k] = "\n".join(r[0] for r in c.execute(text("EXPLAIN (ANALYZE, COSTS OFF, TIMING OFF) " + q)))
    engine.dispose()
    return out
