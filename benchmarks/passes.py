"""Pass summary benchmarks: browsing, maps, reindexing.

    .venv/bin/python benchmarks/passes.py [--json] [--quick]

Figures:
- passes_list_10k_text_s: `tlog passes list` over a SQLite database of
  10,000 passes, run in this process (the command's own time: query,
  formatting, printing): beyond 200 passes it prints aligned plain text,
  which is what this times. Target <= 0.5 s. passes_list_200_rich_s: the
  rich table it prints for up to 200 passes (a database of 200).
  passes_list_10k_json_s: 10,000 with --format json.
  passes_list_10k_process_s: `tlog passes list` as a new process, Python's
  start and tlog's imports included, for information.
- map_40k_geojson_s, map_40k_html_s: `tlog map` of a 100 ha field's cells
  (40,000 cells: 200 passes of 1 km cut every 5 m) to GeoJSON and to HTML,
  in this process. Target <= 2 s each. map_40k_png_s for information.
- reindex_x_realtime: `tlog reindex` of a simulated hour at 1 kHz made as
  ``tlog record`` makes it (``logger.offline.simfile``: every chain in
  10-sample blocks, GNSS at 10 Hz, the controller's outputs) into a new
  SQLite database: recorded time over wall time. Target >= 100. With --quick
  the recording is 1 minute.
"""

from __future__ import annotations

import dataclasses
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from _common import parse, report, simulated_recording
from typer.testing import CliRunner

from logger.agronomy.reindex import reindex
from logger.cli import app
from processing.geo import to_wgs84
from processing.passes import Cell, PassSummary
from storage import summary_db as db


def _summary(i: int, rng: np.random.Generator) -> PassSummary:
    vals: dict[str, object] = {}
    for f in dataclasses.fields(PassSummary):
        vals[f.name] = 0 if f.type == "int" else ("" if f.type == "str" else float(rng.normal(30, 5)))
    t0 = 1_780_000_000 * 10**9 + i * 600 * 10**9
    vals.update(
        number=i % 40 + 1, t_start_ns=t0, t_end_ns=t0 + 150 * 10**9, work_mode=("depth", "fuel", "work-rate")[i % 3]
    )
    vals.update(ended_by="raised", fault_names="", samples=7500, gnss_fixes=1500, distance_m=200.0, area_ha=0.066)
    return PassSummary(**vals)  # type: ignore[arg-type]


def _rec(i: int, field: str) -> db.RecordingInfo:
    return db.RecordingInfo(f"/season/s{i // 40}.mcap", f"session-{i // 40}", 0, "mf8480", "sub-soiler", "", field)


def _bulk_passes(conn: object, recs: list[db.RecordingInfo], summaries: list[PassSummary]) -> list[int]:
    """Insert passes in bulk (one per summary, summary i in recording recs[i]); their ids."""
    from sqlalchemy import select

    db.record_files(conn, {r.path: r for r in recs}.values())  # type: ignore[arg-type]
    ids = dict(conn.execute(select(db.recordings_t.c.path, db.recordings_t.c.id)).all())  # type: ignore[attr-defined]
    fids = dict(conn.execute(select(db.fields_t.c.name, db.fields_t.c.id)).all())  # type: ignore[attr-defined]
    rows = []
    for r, s in zip(recs, summaries, strict=True):
        row = {k: (None if isinstance(v, float) and v != v else v) for k, v in dataclasses.asdict(s).items()}
        rid = ids[r.path]
        row.update(
            session_id=r.session_id, recording_id=rid, end_recording_id=rid, field_id=fids[r.field], tractor=r.tractor
        )
        rows.append(row)
    conn.execute(db.passes_t.insert(), rows)  # type: ignore[attr-defined]
    got = conn.execute(select(db.passes_t.c.id).order_by(db.passes_t.c.id)).all()  # type: ignore[attr-defined]
    return [g[0] for g in got][-len(rows) :]


def build_list_db(path: Path, n: int) -> None:
    engine = db.open_db(path)
    rng = np.random.default_rng(1)
    with db.transaction(engine) as c:
        _bulk_passes(c, [_rec(i, f"field-{i // 400}") for i in range(n)], [_summary(i, rng) for i in range(n)])


def build_map_db(path: Path, passes: int, length_m: float, cell_m: float) -> int:
    engine = db.open_db(path)
    rng = np.random.default_rng(2)
    lat0, lon0 = 52.07, -0.63
    per = int(length_m / cell_m)
    names = [f.name for f in dataclasses.fields(Cell)]
    summaries = [_summary(p, rng) for p in range(passes)]
    for s in summaries:
        s.distance_m, s.area_ha = length_m, length_m * 3.3 / 1e4
    rows = []
    with db.transaction(engine) as c:
        pids = _bulk_passes(c, [_rec(p, "big-field") for p in range(passes)], summaries)
        for p, pid in enumerate(pids):
            x = np.arange(per + 1) * cell_m
            lat, lon = to_wgs84(x, np.full(per + 1, p * 3.3), lat0, lon0)
            vals = rng.normal(35, 4, (per, len(names))).tolist()
            for k in range(per):
                d = dict(zip(["cell_index" if nm == "index" else nm for nm in names], vals[k], strict=True))
                d.update(cell_index=k, samples=180, t_start_ns=k, t_end_ns=k + 1, pass_id=pid, along_m=k * cell_m,
                         length_m=cell_m, lat0_deg=float(lat[k]), lon0_deg=float(lon[k]), lat1_deg=float(lat[k + 1]),
                         lon1_deg=float(lon[k + 1]))  # fmt: skip
                rows.append(d)
        c.execute(db.cells_t.insert(), rows)
    return len(rows)


def _timed_cli(args: list[str], expect: str = "", absent: str = "") -> float:
    """The command's time in this process; its output must hold ``expect`` and
    not ``absent`` (so the figure names what was printed)."""
    r = CliRunner()
    r.invoke(app, args)  # warm: imports, the database's pages
    t = time.perf_counter()
    res = r.invoke(app, args)
    dt = time.perf_counter() - t
    if res.exit_code != 0:
        raise SystemExit(f"tlog {' '.join(args)} failed: {res.output}")
    if (expect and expect not in res.output) or (absent and absent in res.output):
        raise SystemExit(f"tlog {' '.join(args)} printed something else than expected ({expect!r}, not {absent!r})")
    return dt


def main() -> None:
    args = parse(__doc__.splitlines()[0])
    work = Path(tempfile.mkdtemp(prefix="tlog-bench-passes-"))
    rows: list[tuple[str, float, str, str]] = []

    def verdict(ok: bool) -> str:
        return "met" if ok else "MISSED"

    list_db = work / "list.sqlite"
    build_list_db(list_db, 10_000)
    t_list = _timed_cli(["passes", "list", "--db", str(list_db)], "10000 pass(es)", absent="┃")
    rich_db = work / "rich.sqlite"
    build_list_db(rich_db, 200)
    t_rich = _timed_cli(["passes", "list", "--db", str(rich_db)], "┃")  # rich's table rules
    t_json = _timed_cli(["passes", "list", "--db", str(list_db), "--format", "json"])
    t = time.perf_counter()
    subprocess.run(
        [sys.executable, "-m", "logger.cli", "passes", "list", "--db", str(list_db)], check=True, capture_output=True
    )
    t_proc = time.perf_counter() - t
    rows += [
        ("passes_list_10k_text_s", t_list, "<= 0.5", verdict(t_list <= 0.5)),
        ("passes_list_200_rich_s", t_rich, "", ""),
        ("passes_list_10k_json_s", t_json, "", ""),
        ("passes_list_10k_process_s", t_proc, "", "(Python start included)"),
    ]

    map_db = work / "map.sqlite"
    n_cells = build_map_db(map_db, 200, 1000.0, 5.0)
    t_gj = _timed_cli(["map", "--db", str(map_db), "--layer", "soil-resistance", "--out", str(work / "m.geojson")])
    t_html = _timed_cli(["map", "--db", str(map_db), "--layer", "soil-resistance", "--out", str(work / "m.html")])
    t_png = _timed_cli(["map", "--db", str(map_db), "--layer", "soil-resistance", "--out", str(work / "m.png")])
    rows += [
        ("map_cells", float(n_cells), "", ""),
        ("map_40k_geojson_s", t_gj, "<= 2", verdict(t_gj <= 2.0)),
        ("map_40k_html_s", t_html, "<= 2", verdict(t_html <= 2.0)),
        ("map_40k_png_s", t_png, "", ""),
        ("map_40k_geojson_mib", (work / "m.geojson").stat().st_size / 2**20, "", ""),
        ("map_40k_html_mib", (work / "m.html").stat().st_size / 2**20, "", ""),
    ]

    dur = 60.0 if args.quick else 3600.0
    summ, _gen_s, _samples = simulated_recording(dur)
    engine = db.open_db(work / "re.sqlite")
    t = time.perf_counter()
    rep = reindex(engine, summ.files)
    t_re = time.perf_counter() - t
    x = rep.recorded_s / t_re if t_re > 0 else math.inf
    rows += [
        ("reindex_recorded_s", rep.recorded_s, "", ""),
        ("reindex_wall_s", t_re, "", ""),
        ("reindex_passes", float(rep.passes), "", ""),
        ("reindex_x_realtime", x, ">= 100", verdict(x >= 100)),
        ("reindex_file_mib", sum(os.path.getsize(f) for f in summ.files) / 2**20, "", ""),
    ]
    report("tlog pass summaries", rows, args.json)


if __name__ == "__main__":
    main()
