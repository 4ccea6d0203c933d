"""`tlog serve` benchmarks: the web API over a season, served by its own
process on a loopback port, asked by this one.

    .venv/bin/python benchmarks/serve.py [--json] [--quick]

The season: 1,000 passes and 100,000 cells (20 fields of 50 passes of 500 m
cut every 5 m; 25 sessions), written into SQLite, then PostgreSQL where its
server binaries are installed (a throwaway cluster on a loopback port, as the
tests start one). For each database the server (`tlog serve`, uvicorn, one
process) is started and measured over HTTP/1.1 keep-alive from this process,
one request at a time, asking for gzip as a browser does:

- <db>_pass_list_p50_ms / _p99_ms: GET /api/v1/passes (the page's first page:
  100 passes sorted by start, with the total). Target p99 <= 50 ms.
- <db>_pass_list_1000_p99_ms: the same with limit=1000 (every pass), for information.
- <db>_pass_p50_ms / _p99_ms: GET /api/v1/passes/{id} (its full summary; the
  season's recording files are not there, so no time series).
- series_cold_p50_ms / series_warm_p50_ms (not with --quick): the same for a
  pass of a real recording (the offline simulator through the recorder: four
  150 m passes), its time series read from the MCAP file and down-sampled
  (cold: a new number of points each time, so nothing cached; warm: cached).
- <db>_layer_p50_ms / _p99_ms: GET /api/v1/fields/{id}/layers/soil-resistance
  (a field's 5,000 cells as GeoJSON, 1.3 MB, gzip-compressed as the browser
  asks: <db>_layer_kb_gzip). Target p99 <= 300 ms.
- <db>_load_req_s: requests per second under load: a second process keeps 8
  connections busy with the pass list for a few seconds.

--quick: fewer requests and a shorter load (the same season).

--fleet: the office instead: 50 tractors x a season (15,000 passes, 2 million cells) in PostgreSQL/PostGIS,
the pass list, a field's layer, a season difference map and the spatial queries' plans
(benchmarks/serve_fleet.py says what and how).
"""

from __future__ import annotations

import dataclasses
import http.client
import multiprocessing as mp
import os
import shutil
import socket
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
from _common import parse, report

from processing.geo import to_wgs84
from processing.passes import CELL_FIELDS, Cell, PassSummary
from storage import summary_db as db

FIELDS, PASSES_PER_FIELD, CELLS_PER_PASS, SESSIONS = 20, 50, 100, 25
WIDTH_M, CELL_M = 3.3, 5.0


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def build_season(url: str) -> dict[str, Any]:
    """Write the season into a new database at ``url``; its pass and field ids."""
    from sqlalchemy import insert, select

    engine = db.open_db(url)
    rng = np.random.default_rng(7)
    n_pass = FIELDS * PASSES_PER_FIELD
    per_session = n_pass // SESSIONS
    with engine.begin() as c:
        c.execute(insert(db.fields_t), [{"name": f"field-{i:02d}"} for i in range(FIELDS)])
        fids = [r[0] for r in c.execute(select(db.fields_t.c.id).order_by(db.fields_t.c.id))]
        recs = []
        for s in range(SESSIONS):
            f = s * per_session // PASSES_PER_FIELD
            t0 = 1_780_000_000 * 10**9 + s * 86_400 * 10**9
            recs.append({"path": f"/season/s{s:02d}.mcap", "name": f"s{s:02d}.mcap", "session_id": f"session-{s:02d}",
                         "file_index": 0, "tractor": "mf8480", "implement": "sub-soiler", "operator": "",
                         "field_id": fids[f], "source": "bench", "config_identity": "", "start_ns": t0,
                         "end_ns": t0 + 8 * 3600 * 10**9})  # fmt: skip
        c.execute(insert(db.recordings_t), recs)
        rids = [r[0] for r in c.execute(select(db.recordings_t.c.id).order_by(db.recordings_t.c.id))]
        rows = []
        for i in range(n_pass):
            f, line = divmod(i, PASSES_PER_FIELD)
            s = i // per_session
            vals: dict[str, Any] = {}
            for fl in dataclasses.fields(PassSummary):
                vals[fl.name] = 0 if fl.type == "int" else ("" if fl.type == "str" else float(rng.normal(30, 5)))
            t0 = recs[s]["start_ns"] + (i % per_session) * 600 * 10**9
            lat0, lon0 = 52.0 + 0.01 * f, -0.6
            la, lo = to_wgs84(np.array([0.0, 500.0]), np.array([line * WIDTH_M] * 2), lat0, lon0)
            vals.update(number=i % per_session + 1, t_start_ns=t0, t_end_ns=t0 + 360 * 10**9,
                        work_mode=("depth", "fuel", "work-rate")[i % 3], set_depth_mm=(300.0, 350.0, 400.0)[i % 3],
                        ended_by="raised", fault_names="", samples=18000, gnss_fixes=3600, distance_m=500.0,
                        area_ha=500 * WIDTH_M / 10_000, start_lat_deg=float(la[0]), start_lon_deg=float(lo[0]),
                        end_lat_deg=float(la[1]), end_lon_deg=float(lo[1]), cell_m=CELL_M)  # fmt: skip
            vals.update(session_id=recs[s]["session_id"], recording_id=rids[s], end_recording_id=rids[s],
                        field_id=fids[f], tractor="mf8480")  # fmt: skip
            rows.append(vals)
        c.execute(insert(db.passes_t), rows)
        pids = [r[0] for r in c.execute(select(db.passes_t.c.id).order_by(db.passes_t.c.id))]
    cols = ["pass_id", "cell_index", *[f for f in CELL_FIELDS if f != "index"]]
    e = np.arange(CELLS_PER_PASS + 1) * CELL_M
    cells: list[tuple[Any, ...]] = []
    for i in range(n_pass):
        f, line = divmod(i, PASSES_PER_FIELD)
        la, lo = to_wgs84(e, np.full(e.shape, line * WIDTH_M), 52.0 + 0.01 * f, -0.6)
        v = rng.normal(35, 5, size=(CELLS_PER_PASS, len(CELL_FIELDS))).tolist()
        t0 = rows[i]["t_start_ns"]
        for j in range(CELLS_PER_PASS):
            cell = dict(zip(CELL_FIELDS, v[j], strict=True))
            for k, kind in CELL_TYPES.items():  # the columns that are not floats
                cell[k] = int(cell[k]) if kind == "int" else ("wheel" if k == "depth_source" else "high")
            cell.update(t_start_ns=t0 + j * 3 * 10**9, t_end_ns=t0 + (j + 1) * 3 * 10**9, samples=150,
                        lat0_deg=float(la[j]), lon0_deg=float(lo[j]), lat1_deg=float(la[j + 1]),
                        lon1_deg=float(lo[j + 1]))  # fmt: skip
            cell["pass_id"], cell["cell_index"] = pids[i], j
            cells.append(tuple(cell[k] for k in cols))
    _bulk(engine, "cell", cols, cells)
    engine.dispose()
    return {"passes": pids, "fields": fids}


#: the cell columns that are not floats: their type's name
CELL_TYPES = {f.name: str(f.type) for f in dataclasses.fields(Cell) if str(f.type) in ("int", "str")}


def _bulk(engine: Any, table: str, cols: list[str], rows: list[tuple[Any, ...]]) -> None:
    """Rows in bulk through the driver: COPY on PostgreSQL, executemany on SQLite; then ANALYZE."""
    raw = engine.raw_connection()
    try:
        cur = raw.cursor()
        if engine.dialect.name == "postgresql":
            with cur.copy(f"COPY {table} ({', '.join(cols)}) FROM STDIN") as cp:
                for r in rows:
                    cp.write_row(r)
        else:
            cur.executemany(f"INSERT INTO {table} ({', '.join(cols)}) VALUES ({', '.join('?' * len(cols))})", rows)
        cur.execute("ANALYZE")
        raw.commit()
    finally:
        raw.close()


class Server:
    """`tlog serve` in a process of its own."""

    def __init__(self, url: str, *extra: str) -> None:
        self.port = _free_port()
        self.proc = subprocess.Popen(
            [sys.executable, "-P", "-m", "logger.cli", "serve", "--db", url, "--listen", f"127.0.0.1:{self.port}",
             *extra],
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
        )  # fmt: skip
        deadline = time.monotonic() + 60
        while True:
            try:
                c = http.client.HTTPConnection("127.0.0.1", self.port, timeout=5)
                c.request("GET", "/api/v1/info")
                if c.getresponse().status == 200:
                    c.close()
                    break
            except OSError:
                pass
            if self.proc.poll() is not None or time.monotonic() > deadline:
                raise SystemExit(f"the server did not start: {self.proc.stdout.read() if self.proc.stdout else ''}")
            time.sleep(0.2)

    def stop(self) -> None:
        self.proc.terminate()
        try:
            self.proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()


#: as the page's browser asks (the server compresses large answers)
HEADERS = {"Accept-Encoding": "gzip"}


def _latencies_ms(port: int, paths: list[str], sizes: list[int] | None = None) -> list[float]:
    """Each request's time to the last byte of its answer, ms (one keep-alive connection, one at a time)."""
    conn = http.client.HTTPConnection("127.0.0.1", port, timeout=30)
    out = []
    for p in paths:
        t = time.perf_counter()
        conn.request("GET", p, headers=HEADERS)
        r = conn.getresponse()
        body = r.read()
        out.append((time.perf_counter() - t) * 1000)
        if r.status != 200:
            raise SystemExit(f"GET {p}: {r.status} {body[:200]!r}")
        if sizes is not None:
            sizes.append(len(body))
    conn.close()
    return out


def _pct(v: list[float], q: float) -> float:
    return float(np.percentile(np.asarray(v), q))


def _load_worker(port: int, path: str, seconds: float, conns: int, q: Any) -> None:
    """The load: ``conns`` keep-alive connections, each a thread, for ``seconds``; puts (requests, errors)."""
    done = [0] * conns
    errors = [0] * conns
    end = time.monotonic() + seconds

    def run(k: int) -> None:
        c = http.client.HTTPConnection("127.0.0.1", port, timeout=30)
        while time.monotonic() < end:
            c.request("GET", path, headers=HEADERS)
            r = c.getresponse()
            r.read()
            done[k] += 1
            errors[k] += r.status != 200
        c.close()

    ts = [threading.Thread(target=run, args=(k,)) for k in range(conns)]
    for t in ts:
        t.start()
    for t in ts:
        t.join()
    q.put((sum(done), sum(errors)))


def measure(name: str, url: str, quick: bool) -> list[tuple[str, float, str, str]]:
    t = time.perf_counter()
    ids = build_season(url)
    build_s = time.perf_counter() - t
    srv = Server(url)
    rows: list[tuple[str, float, str, str]] = []
    try:
        n = 40 if quick else 300
        rng = np.random.default_rng(1)
        _latencies_ms(srv.port, ["/api/v1/passes"] * 10)  # warm-up: imports, pool, page cache
        lat = _latencies_ms(srv.port, ["/api/v1/passes"] * n)
        all_ = _latencies_ms(srv.port, ["/api/v1/passes?limit=1000"] * (n // 3))
        one = _latencies_ms(srv.port, [f"/api/v1/passes/{int(rng.choice(ids['passes']))}" for _ in range(n)])
        fields = [int(rng.choice(ids["fields"])) for _ in range(n // 5 if quick else n // 3)]
        _latencies_ms(srv.port, ["/api/v1/fields/1/layers/soil-resistance"] * 2)
        sizes: list[int] = []
        layer = _latencies_ms(srv.port, [f"/api/v1/fields/{f}/layers/soil-resistance" for f in fields], sizes)
        q: Any = mp.get_context("spawn").Queue()
        seconds = 2.0 if quick else 10.0
        p = mp.get_context("spawn").Process(target=_load_worker, args=(srv.port, "/api/v1/passes", seconds, 8, q))
        p.start()
        done, errors = q.get(timeout=seconds + 60)
        p.join()
        if errors:
            raise SystemExit(f"{errors} requests of the load failed")
        p99 = _pct(lat, 99)
        lp99 = _pct(layer, 99)
        rows += [
            (f"{name}_season_build_s", build_s, "", ""),
            (f"{name}_pass_list_p50_ms", _pct(lat, 50), "", ""),
            (f"{name}_pass_list_p99_ms", p99, "<= 50", "PASS" if p99 <= 50 else "FAIL"),
            (f"{name}_pass_list_1000_p99_ms", _pct(all_, 99), "", ""),
            (f"{name}_pass_p50_ms", _pct(one, 50), "", ""),
            (f"{name}_pass_p99_ms", _pct(one, 99), "", ""),
            (f"{name}_layer_p50_ms", _pct(layer, 50), "", ""),
            (f"{name}_layer_p99_ms", lp99, "<= 300", "PASS" if lp99 <= 300 else "FAIL"),
            (f"{name}_layer_kb_gzip", statistics.median(sizes) / 1024, "", ""),
            (f"{name}_load_req_s", done / seconds, "", ""),
        ]
    finally:
        srv.stop()
    return rows


def series_figures() -> list[tuple[str, float, str, str]]:
    """A pass's time series from its MCAP file: cold (read and down-sampled) and cached."""
    from fieldsim import FieldSpec, SimSpec
    from logger.agronomy.feed import open_summary_log
    from logger.offline.simfile import write_simulated_recording
    from logger.runtime.record import RecordOptions
    from processing.config import load_preset
    from storage.mcap_io import WriterOptions

    with tempfile.TemporaryDirectory(prefix="tlog-bench-series-") as d:
        out = Path(d)
        opts = RecordOptions(out, writer=WriterOptions(fsync=False), min_free_bytes=0, field_name="f",
                             db=str(out / "tlog.sqlite"), summary_log=open_summary_log)  # fmt: skip
        spec = SimSpec(seed=5, field=FieldSpec(passes=4, length_m=150.0))
        write_simulated_recording(load_preset("mf8480"), spec, 560.0, opts)
        srv = Server(str(out / "tlog.sqlite"), "--recordings", str(out))
        try:
            cold = _latencies_ms(srv.port, [f"/api/v1/passes/2?points={600 + i}" for i in range(10)])
            warm = _latencies_ms(srv.port, ["/api/v1/passes/2?points=600"] * 20)
        finally:
            srv.stop()
    return [("series_cold_p50_ms", _pct(cold, 50), "", ""), ("series_warm_p50_ms", _pct(warm, 50), "", "")]


def _pg_bindir() -> Path | None:
    found = sorted(Path("/usr/lib/postgresql").glob("*/bin/initdb"), key=lambda p: int(p.parts[-3]))
    if found:
        return found[-1].parent
    w = shutil.which("initdb")
    return Path(w).parent if w else None


class Postgres:
    """A throwaway PostgreSQL cluster on a loopback port (as tests/conftest.py starts one)."""

    def __init__(self, bindir: Path) -> None:
        self.bindir = bindir
        self.root = Path(tempfile.mkdtemp(prefix="tlog-bench-pg-"))
        self.as_user: list[str] = []
        if os.geteuid() == 0:
            self.as_user = ["runuser", "-u", "postgres", "--"]
            shutil.chown(self.root, "postgres")
        self.port = _free_port()
        data = self.root / "data"
        subprocess.run([*self.as_user, str(bindir / "initdb"), "-D", str(data), "-A", "trust", "-U", "tlog", "-E",
                        "UTF8"], check=True, capture_output=True)  # fmt: skip
        opts = f"-p {self.port} -k {self.root} -c listen_addresses=127.0.0.1 -c fsync=off"
        subprocess.run([*self.as_user, str(bindir / "pg_ctl"), "-D", str(data), "-o", opts, "-l",
                        str(self.root / "log"), "-w", "start"], check=True, capture_output=True)  # fmt: skip
        self.url = f"postgresql+psycopg://tlog@127.0.0.1:{self.port}/postgres"

    def stop(self) -> None:
        subprocess.run([*self.as_user, str(self.bindir / "pg_ctl"), "-D", str(self.root / "data"), "-m", "fast",
                        "stop"], capture_output=True)  # fmt: skip
        shutil.rmtree(self.root, ignore_errors=True)


def fleet_main(quick: bool, as_json: bool) -> None:
    """``--fleet``: the office database of 50 tractors x a season (see benchmarks/serve_fleet.py)."""
    import serve_fleet as sf

    bindir = _pg_bindir()
    if bindir is None:
        raise SystemExit("--fleet needs PostgreSQL with PostGIS (Debian: postgresql, postgresql-15-postgis-3)")
    pg = Postgres(bindir)
    try:
        nt, fpt, n = (5, 2, 20) if quick else (50, 5, 100)
        got = sf.fill(pg.url, nt, fpt, 30, 133)
        nf = got["fields"]
        srv = Server(pg.url)
        try:
            rows: list[tuple[str, float, str, str]] = [
                ("fleet_passes", got["passes"], "", ""), ("fleet_cells", got["cells"], "", ""),
                ("fleet_fill_s", got["fill_s"], "", "")]  # fmt: skip
            _latencies_ms(srv.port, ["/api/v1/passes"] * 3)
            lat = _latencies_ms(srv.port, ["/api/v1/passes"] * n)
            rows += [("fleet_pass_list_p50_ms", _pct(lat, 50), "", ""),
                     ("fleet_pass_list_p99_ms", _pct(lat, 99), "<= 50", "ok" if _pct(lat, 99) <= 50 else "MISSED")]
            lat = _latencies_ms(srv.port, [f"/api/v1/passes?tractor=t{k % nt}" for k in range(n)])
            rows.append(("fleet_pass_list_tractor_p99_ms", _pct(lat, 99), "", ""))
            layer = [f"/api/v1/fields/{k % nf + 1}/layers/soil-resistance?since=2027-01-01" for k in range(n // 2)]
            sizes: list[int] = []
            lat = _latencies_ms(srv.port, layer, sizes)
            rows += [("fleet_layer_p50_ms", _pct(lat, 50), "", ""),
                     ("fleet_layer_p99_ms", _pct(lat, 99), "<= 300", "ok" if _pct(lat, 99) <= 300 else "MISSED"),
                     ("fleet_layer_kb_gzip", float(np.median(sizes)) / 1024, "", "")]  # fmt: skip
            diff = [f"/api/v1/fields/{k + 1}/seasons/difference?a=2026&b=2027" for k in range(3 if quick else 6)]
            lat = _latencies_ms(srv.port, diff)
            med = float(np.median(lat[1:]))
            # the server's first one also imports GSTools and SciPy's optimiser (seconds, once per process)
            rows += [("fleet_season_difference_first_ms", lat[0], "", ""),
                     ("fleet_season_difference_ms", med, "<= 2000", "ok" if med <= 2000 else "MISSED")]
        finally:
            srv.stop()
        plans = sf.plans(pg.url)
    finally:
        pg.stop()
    if not as_json:
        for k, v in plans.items():
            print(f"EXPLAIN {k}:\n{v}\n")
    report(f"tlog serve over the office: {got['passes']:,} passes, {got['cells']:,} cells of {nt} tractors", rows,
           as_json)  # fmt: skip


def main() -> None:
    fleet = "--fleet" in sys.argv
    if fleet:
        sys.argv.remove("--fleet")
    args = parse(__doc__.splitlines()[0])
    if fleet:
        fleet_main(args.quick, args.json)
        return
    rows: list[tuple[str, float, str, str]] = []
    bindir = _pg_bindir()
    # the PostgreSQL cluster starts (its own processes) while SQLite is measured
    started: dict[str, Any] = {}

    def start_pg() -> None:
        try:
            started["pg"] = Postgres(bindir)  # type: ignore[arg-type]
        except Exception as exc:  # reported below; SQLite's figures stand
            started["error"] = exc

    starter = threading.Thread(target=start_pg) if bindir is not None else None
    if starter is not None:
        starter.start()
    try:
        with tempfile.TemporaryDirectory(prefix="tlog-bench-serve-") as d:
            rows += measure("sqlite", str(Path(d) / "season.sqlite"), args.quick)
    finally:
        if starter is not None:
            starter.join()
    pg = started.get("pg")
    if pg is not None:
        try:
            rows += measure("postgresql", pg.url, args.quick)
        finally:
            pg.stop()
    elif "error" in started:
        print(f"PostgreSQL did not start ({started['error']}): its figures are left out", file=sys.stderr)
    elif not args.json:
        print("PostgreSQL is not installed: its figures are left out", file=sys.stderr)
    if not args.quick:
        rows += series_figures()
    report("tlog serve: the web API over a season of 1,000 passes and 100,000 cells", rows, args.json)


if __name__ == "__main__":
    main()
