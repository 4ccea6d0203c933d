"""`tlog serve` over the office database: two tractors' passes synced by the
fleet's own office node into PostgreSQL, the tractor column and filter, the
tractors' panel, and a pass's time series read from the office's copies
(synced, and live) of its recording."""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import pytest
import zenoh

from logger.fleet.office import OfficeNode
from logger.fleet.sync import SyncClient
from storage import fleet_db
from storage import summary_db as sdb


@pytest.fixture(scope="session")
def t2_recording(tmp_path_factory: pytest.TempPathFactory, preset):  # type: ignore[no-untyped-def]
    """Tractor t2's recording folder: one short pass, one file, its SQLite summary database."""
    from fieldsim import FieldSpec, SimSpec
    from logger.agronomy.feed import open_summary_log
    from logger.offline.simfile import write_simulated_recording
    from logger.runtime.record import RecordOptions
    from storage.mcap_io import WriterOptions

    out = tmp_path_factory.mktemp("t2-recording")
    opts = RecordOptions(out, writer=WriterOptions(fsync=False), min_free_bytes=0, field_name="top-piece",
                         db=str(out / "tlog.sqlite"), summary_log=open_summary_log)  # fmt: skip
    s = write_simulated_recording(preset, SimSpec(seed=4, field=FieldSpec(passes=1, length_m=40.0)), 50.0, opts,
                                  tractor="t2")  # fmt: skip
    assert s.passes == 1 and len(s.files) == 1 and not s.db_error
    return SimpleNamespace(dir=out, files=list(s.files), db=out / "tlog.sqlite")


def _sync(open_tractor: Callable[..., zenoh.Session], tractor: str, folder: Path, files: bool = True) -> None:
    s = open_tractor(tractor)
    time.sleep(0.3)
    rep = SyncClient(s, tractor, folder, folder / "tlog.sqlite", settle_s=0.0).run(files=files)
    assert rep.complete, rep.errors


@pytest.fixture()
def office_db(  # type: ignore[no-untyped-def]
    open_office: Callable[[], zenoh.Session], open_tractor: Callable[..., zenoh.Session], pg_url: str,
    tmp_path: Path, t1_dir: Path, t2_recording,
) -> SimpleNamespace:
    """The office database after t1 synced everything and t2 only its passes (its file still on the tractor)."""
    import shutil

    t2_dir = tmp_path / "t2"
    shutil.copytree(t2_recording.dir, t2_dir)
    node = OfficeNode(open_office(), tmp_path / "office", pg_url, flush_s=0.2)
    try:
        _sync(open_tractor, "t1", t1_dir)
        _sync(open_tractor, "t2", t2_dir, files=False)
        time.sleep(0.5)  # the ledger's writes
    finally:
        node.close()
    return SimpleNamespace(url=pg_url, out=tmp_path / "office", t1=t1_dir, t2=t2_dir)


def _client(db: str, recordings: Path | None = None) -> Any:
    from starlette.testclient import TestClient

    from logger.agronomy.web.app import ServeOptions, create_app

    return TestClient(create_app(ServeOptions(db=db, recordings=recordings)))


def _series_of(c: Any, pass_id: int) -> dict[str, Any]:
    r = c.get(f"/api/v1/passes/{pass_id}", params={"points": 50})
    assert r.status_code == 200, r.text
    return dict(r.json()["series"])


def test_every_tractors_passes_the_filter_the_panel_and_series_from_the_offices_copies(office_db) -> None:  # type: ignore[no-untyped-def]
    local = {t: sdb.list_passes(sdb.open_db(getattr(office_db, t) / "tlog.sqlite")) for t in ("t1", "t2")}
    with _client(office_db.url) as c:
        assert c.get("/api/v1/info").json()["office"] is True
        every = c.get("/api/v1/passes", params={"sort": "tractor"}).json()
        assert every["total"] == 3
        assert [p["tractor"] for p in every["passes"]] == ["t1", "t1", "t2"]
        for t in ("t1", "t2"):
            mine = c.get("/api/v1/passes", params={"tractor": t}).json()
            assert {p["tractor"] for p in mine["passes"]} == {t}
            assert sorted((p["session_id"], p["number"]) for p in mine["passes"]) == sorted(
                (p["session_id"], p["number"]) for p in local[t])
        assert c.get("/api/v1/passes", params={"tractor": "t3"}).json()["total"] == 0

        tractors = {t["tractor"]: t for t in c.get("/api/v1/tractors").json()}
        assert sorted(tractors) == ["t1", "t2"]
        for t in ("t1", "t2"):
            newest = max(local[t], key=lambda p: p["t_end_ns"])
            np_ = tractors[t]["newest_pass"]
            row = c.get(f"/api/v1/passes/{np_['id']}", params={"points": 0}).json()["summary"]
            assert (row["tractor"], row["session_id"], row["number"]) == (t, newest["session_id"], newest["number"])
            assert tractors[t]["passes"] == len(local[t])
        t1, t2 = tractors["t1"]["office"], tractors["t2"]["office"]
        assert (t1["pending_files"], t1["pending_passes"], t1["files"]) == (0, 0, 3)
        assert t2["pending_files"] == 1 and t2["pending_passes"] == 0 and t2["files"] == 0
        assert t1["last_seen_utc"] and t1["last_sync_utc"]

        # t1's passes: the series from the office's synced copies, as the tractor's own files give it
        with _client(str(office_db.t1 / "tlog.sqlite"), office_db.t1) as own:
            mine = {(p["session_id"], p["number"]): p["id"] for p in own.get("/api/v1/passes").json()["passes"]}
            for p in c.get("/api/v1/passes", params={"tractor": "t1"}).json()["passes"]:
                at_office = _series_of(c, p["id"])
                assert at_office["available"] and at_office["copy"] == "synced", at_office
                on_tractor = _series_of(own, mine[(p["session_id"], p["number"])])
                assert on_tractor["copy"] == "recording" and on_tractor["samples"] > 1000
                assert {k: v for k, v in at_office.items() if k != "copy"} == {
                    k: v for k, v in on_tractor.items() if k != "copy"}
        _tracks_are_the_gnss_path(c, office_db)
        # t2's file is not at the office yet: the summary without its series, saying where it was looked for
        (p2,) = c.get("/api/v1/passes", params={"tractor": "t2"}).json()["passes"]
        s2 = _series_of(c, p2["id"])
        assert not s2["available"] and "office's synced and live copies" in s2["reason"]


def _tracks_are_the_gnss_path(c: Any, office_db: SimpleNamespace) -> None:
    """Each t1 pass's geometry at the office (PostGIS) is its track: every GNSS fix the tractor recorded
    within the pass (read from its files) within 0.1 m of it; the page's outlines draw it. (The simulated
    passes are straight and RTK-fixed to 1 cm: two points may do; tests/storage/test_fleet_db.py bends one.)"""
    from sqlalchemy import create_engine, text

    import schemas
    from logger.runtime import bus
    from schemas import messages_pb2 as pb
    from storage.mcap_scan import ScanReport, scan_raw

    key = bus.chain_key("t1", "gnss")
    fixes = []
    for f in sorted(office_db.t1.glob("*.mcap")):
        for _cid, _seq, log, _pub, data in scan_raw(f, ScanReport(str(f)), lambda ch: ch.topic == key):
            m = schemas.decode(pb.GnssFix, data)
            fixes.append((log, m.lat_deg, m.lon_deg))
    eng = create_engine(office_db.url)
    try:
        if not fleet_db.has_geometry(eng):
            pytest.skip("PostGIS is not installed (Debian: postgresql-15-postgis-3, as .ci/run installs)")
        rows = c.get("/api/v1/passes", params={"tractor": "t1"}).json()["passes"]
        for p in rows:
            inside = [(la, lo) for t, la, lo in fixes if p["t_start_ns"] <= t <= p["t_end_ns"]]
            assert len(inside) > 100
            with eng.connect() as conn:
                n, far = conn.execute(text(
                    "SELECT ST_NPoints(p.geom), max(ST_Distance(p.geom::geography,"
                    " ST_SetSRID(ST_MakePoint(x.lon, x.lat), 4326)::geography)) FROM pass p,"
                    " unnest(CAST(:lat AS double precision[]), CAST(:lon AS double precision[])) AS x(lat, lon)"
                    " WHERE p.id = :id GROUP BY p.geom"),
                    {"id": p["id"], "lat": [a for a, _ in inside], "lon": [b for _, b in inside]}).one()  # fmt: skip
            assert n >= 2 and far <= 0.1 + 0.01, (p["id"], n, far)
            fid = p["field_id"]
            outline = [f for f in c.get(f"/api/v1/fields/{fid}/outlines").json()["features"]
                       if f["properties"]["id"] == p["id"]]  # fmt: skip
            assert len(outline) == 1 and len(outline[0]["geometry"]["coordinates"]) == n
    finally:
        eng.dispose()


def test_a_file_the_office_holds_live_gives_the_series_from_its_live_recording(office_db, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    """The office's live file of t2's session (log times on the office's clock as the messages arrived: here
    0.2 to 0.6 s late) stands in for the file the tractor never had to send: the pass's stretch of it, give
    or take the link's latency."""
    import numpy as np
    from sqlalchemy import create_engine

    import schemas
    from storage.mcap_io import McapWriter
    from storage.mcap_scan import ScanReport, scan_raw

    (src,) = sorted(office_db.t2.glob("*.mcap"))
    live_dir = office_db.out / "t2" / "live"
    live_dir.mkdir(parents=True, exist_ok=True)
    live = live_dir / "tlog_t2_20990101T000000Z_0000.mcap"
    session = sdb.list_passes(sdb.open_db(office_db.t2 / "tlog.sqlite"))[0]["session_id"]
    rep = ScanReport(str(src))
    msgs = list(scan_raw(src, rep, lambda ch: ch.topic == "tlog/t2/derived/state"))
    assert len(msgs) > 1000
    with McapWriter(live, fsync=False, schema_for=schemas.schema_for) as w:
        w.metadata("tlog.recording", {"tractor_id": "t2", "copy": "live", "tractor_session_id": session})
        late = np.random.default_rng(1).uniform(0.2e9, 0.6e9, len(msgs)).astype(np.int64)
        for (_cid, seq, log, pub, data), d in zip(msgs, late.tolist(), strict=True):
            w.write("tlog/t2/derived/state", "tlog.v1.DerivedState", data, log + d, pub, seq)
    eng = create_engine(office_db.url)
    with eng.begin() as c:
        fleet_db.record_file(c, "t2", live.name, "live", str(live), "complete", time.time_ns(), session_id=session)
        fleet_db.record_file(c, "t2", src.name, "live", str(live), "complete", time.time_ns(), session_id=session)
    eng.dispose()
    with _client(office_db.url) as c, _client(str(office_db.t2 / "tlog.sqlite"), office_db.t2) as own:
        (p2,) = c.get("/api/v1/passes", params={"tractor": "t2"}).json()["passes"]
        at_office = _series_of(c, p2["id"])
        assert at_office["available"] and at_office["copy"] == "live" and at_office["files"] == [live.name]
        (mine,) = own.get("/api/v1/passes").json()["passes"]
        on_tractor = _series_of(own, mine["id"])
        # the stretch read is the pass's, shifted by the median latency (0.4 s: 20 samples at 50 Hz)
        assert abs(at_office["samples"] - on_tractor["samples"]) <= 21
        assert 0 <= at_office["t_s"][0] < 1.0 and p2["duration_s"] - 1.0 < at_office["t_s"][-1] <= p2["duration_s"]
        assert np.nanmean(np.array(at_office["fx_kn"], dtype=float)) == pytest.approx(
            np.nanmean(np.array(on_tractor["fx_kn"], dtype=float)), rel=0.02)


def test_the_page_in_chromium_shows_the_tractors_and_filters_by_one(office_db) -> None:  # type: ignore[no-untyped-def]
    """`tlog serve` (its own process) over the office database, in Debian's Chromium: the Tractors page, a
    tractor's link to its passes, the pass table's tractor filter; nothing fetched from elsewhere."""
    import shutil
    import signal
    import socket
    import subprocess
    import sys
    import urllib.request
    from urllib.parse import urlsplit

    pytest.importorskip("playwright.sync_api", reason="the playwright package is not installed (a dev dependency)")
    from playwright.sync_api import sync_playwright

    chromium = next((p for p in ("/usr/bin/chromium", "/usr/bin/chromium-browser") if Path(p).exists()),
                    shutil.which("chromium"))  # fmt: skip
    if chromium is None:
        pytest.skip("Chromium is not installed (Debian: apt-get install chromium, as .ci/run does)")
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = int(s.getsockname()[1])
    base = f"http://127.0.0.1:{port}"
    cmd = [str(Path(sys.executable).parent / "tlog"), "serve", "--db", office_db.url, "--listen", f"127.0.0.1:{port}"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    urls: list[str] = []
    try:
        deadline = time.monotonic() + 30
        while True:
            assert proc.poll() is None, proc.stdout.read() if proc.stdout else ""
            try:
                with urllib.request.urlopen(base + "/api/v1/info", timeout=2):
                    break
            except OSError:
                assert time.monotonic() < deadline, "the server did not answer within 30 s"
                time.sleep(0.2)
        with sync_playwright() as p:
            args = ["--no-sandbox", "--disable-gpu", "--disable-background-networking"]
            browser = p.chromium.launch(executable_path=chromium, headless=True, args=args)
            page = browser.new_page()
            page.on("request", lambda r: urls.append(r.url))
            page.goto(base + "/#/fleet")
            page.wait_for_selector("main[data-ready='1'][data-route='fleet']", timeout=20_000)
            rows = page.locator("[data-testid=tractor-row]")
            assert [rows.nth(i).get_attribute("data-tractor") for i in range(rows.count())] == ["t1", "t2"]
            assert "waiting" in page.inner_text("[data-testid=fleet-table] thead")
            page.click("[data-testid=tractor-row][data-tractor='t2'] a:text('t2')")
            page.wait_for_selector("main[data-ready='1'][data-route='passes'] [data-testid=pass-row]")
            shown = page.locator("[data-testid=pass-row] [data-testid=tractor]").all_inner_texts()
            assert shown == ["t2"]
            page.select_option("[data-testid=filters] select[name=tractor]", "t1")
            page.click("[data-testid=apply-filters]")
            page.wait_for_function("() => location.hash.includes('tractor=t1')")
            page.wait_for_selector("main[data-ready='1'][data-route='passes'] [data-testid=pass-row]")
            shown = page.locator("[data-testid=pass-row] [data-testid=tractor]").all_inner_texts()
            assert shown == ["t1", "t1"]
            browser.close()
    finally:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    web = [u for u in urls if urlsplit(u).scheme.startswith("http")]
    assert web and all(urlsplit(u).netloc == f"127.0.0.1:{port}" for u in web)


@pytest.fixture(scope="session")
def t3_recording(tmp_path_factory: pytest.TempPathFactory, preset):  # type: ignore[no-untyped-def]
    """Tractor t3's recording folder: t1's field (seed 3, two 60 m passes) a season later (2027-06-01),
    the soil 50 % harder in a 10 m disc (fieldsim's SoilChange), its SQLite summary database."""
    import dataclasses

    from fieldsim import FieldSpec, SimSpec, SoilChange
    from logger.agronomy.feed import open_summary_log
    from logger.offline.simfile import write_simulated_recording
    from logger.runtime.record import RecordOptions
    from storage.mcap_io import WriterOptions

    out = tmp_path_factory.mktemp("t3-recording")
    spec = SimSpec(seed=3, field=FieldSpec(passes=2, length_m=60.0), start_utc_ns=1_811_829_600 * 10**9)
    spec = dataclasses.replace(spec, soil=dataclasses.replace(spec.soil, changes=(SoilChange(30.0, 1.65, 10.0, 0.5),)))
    opts = RecordOptions(out, writer=WriterOptions(fsync=False), min_free_bytes=0, field_name="long-acre",
                         db=str(out / "tlog.sqlite"), summary_log=open_summary_log)  # fmt: skip
    s = write_simulated_recording(preset, spec, 120.0, opts, tractor="t3")
    assert s.passes == 2 and not s.db_error
    return SimpleNamespace(dir=out, db=out / "tlog.sqlite")


def _shot(page: Any, name: str) -> None:
    """A screenshot of the page, checked not blank; into $TLOG_WEB_SCREENSHOTS (e.g. docs/) when set, as
    the web tests' own (tests/logger/agronomy/web/test_browser.py) are."""
    import os

    from PIL import Image

    dest = os.environ.get("TLOG_WEB_SCREENSHOTS")
    path = Path(dest) / f"tlog-office-{name}.png" if dest else None
    png = page.screenshot()
    import io

    img = Image.open(io.BytesIO(png))
    assert img.size[0] >= 800 and len(img.convert("RGB").getcolors(1 << 20) or []) > 50, f"{name}: a blank screenshot"
    if path is not None:
        img.convert("RGB").quantize(colors=256, method=Image.Quantize.MEDIANCUT).save(path, optimize=True)


def test_the_office_page_in_chromium_tractors_charts_a_boundary_and_two_seasons(  # type: ignore[no-untyped-def]
    open_office: Callable[[], zenoh.Session], open_tractor: Callable[..., zenoh.Session], pg_url: str,
    tmp_path: Path, t1_dir: Path, t2_recording, t3_recording,
) -> None:
    """The office node fills PostgreSQL from three tractors (t1 synced whole, t2 and t3 their passes; t3 is
    t1's field a season later, synced after `tlog field import` gave the field a boundary around the passes:
    the office places them as it writes them; every simulated tractor starts at the simulator's origin, so
    t2's pass lies in it too). Then `tlog serve` over
    it in Chromium: every tractor in the pass table and the tractor filter, a t1 pass's charts from the
    office's synced copy, the field with its boundary and seasons, and the season difference map."""
    import shutil
    import signal
    import socket
    import subprocess
    import sys
    import urllib.request
    from urllib.parse import urlsplit

    import numpy as np
    from typer.testing import CliRunner

    from fieldsim import FieldSpec
    from fieldsim.sensors import local_to_wgs84
    from logger.cli import app

    pytest.importorskip("playwright.sync_api", reason="the playwright package is not installed (a dev dependency)")
    from playwright.sync_api import sync_playwright

    chromium = next((p for p in ("/usr/bin/chromium", "/usr/bin/chromium-browser") if Path(p).exists()),
                    shutil.which("chromium"))  # fmt: skip
    if chromium is None:
        pytest.skip("Chromium is not installed (Debian: apt-get install chromium, as .ci/run does)")
    t2_dir, t3_dir = tmp_path / "t2", tmp_path / "t3"
    shutil.copytree(t2_recording.dir, t2_dir)
    shutil.copytree(t3_recording.dir, t3_dir)
    # the boundary: around the simulated field (every tractor's passes start at the simulator's origin)
    lat, lon = local_to_wgs84(FieldSpec(), np.array([-20.0, 80.0, 80.0, -20.0, -20.0]),
                              np.array([-3.0, -3.0, 6.5, 6.5, -3.0]))  # fmt: skip
    gj = tmp_path / "long-acre.geojson"
    gj.write_text(json.dumps({"type": "Polygon", "coordinates": [
        [[a, b] for a, b in zip(lon.tolist(), lat.tolist(), strict=True)]]}))
    node = OfficeNode(open_office(), tmp_path / "office", pg_url, flush_s=0.2)
    try:
        _sync(open_tractor, "t1", t1_dir)
        _sync(open_tractor, "t2", t2_dir, files=False)
        time.sleep(0.5)
        r = CliRunner().invoke(app, ["field", "import", str(gj), "--name", "long-acre", "--farm", "Manor", "--db",
                                     pg_url])  # fmt: skip
        assert r.exit_code == 0, r.output
        assert "3 passes placed by where they ran: 3 in long-acre, 0 outside every boundary" in r.output, r.output
        # t3's passes arrive after the boundary: the office places them as it writes them
        _sync(open_tractor, "t3", t3_dir, files=False)
        time.sleep(0.5)
    finally:
        node.close()

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = int(s.getsockname()[1])
    base = f"http://127.0.0.1:{port}"
    cmd = [str(Path(sys.executable).parent / "tlog"), "serve", "--db", pg_url, "--listen", f"127.0.0.1:{port}",
           "--recordings", str(tmp_path / "office")]  # fmt: skip
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    urls: list[str] = []
    try:
        deadline = time.monotonic() + 30
        while True:
            assert proc.poll() is None, proc.stdout.read() if proc.stdout else ""
            try:
                with urllib.request.urlopen(base + "/api/v1/info", timeout=2):
                    break
            except OSError:
                assert time.monotonic() < deadline, "the server did not answer within 30 s"
                time.sleep(0.2)
        with sync_playwright() as p:
            args = ["--no-sandbox", "--disable-gpu", "--disable-background-networking"]
            browser = p.chromium.launch(executable_path=chromium, headless=True, args=args)
            page = browser.new_page(viewport={"width": 1280, "height": 860})
            page.on("request", lambda r: urls.append(r.url))
            ready = "main[data-ready='1'][data-route='{}']"
            # the pass table: every tractor's passes, then the filter
            page.goto(base + "/#/passes")
            page.wait_for_selector(ready.format("passes") + " [data-testid=pass-row]")
            shown = page.locator("[data-testid=pass-row] [data-testid=tractor]").all_inner_texts()
            assert sorted(shown) == ["t1", "t1", "t2", "t3", "t3"]
            _shot(page, "passes")
            page.select_option("[data-testid=filters] select[name=tractor]", "t3")
            page.click("[data-testid=apply-filters]")
            page.wait_for_function("() => location.hash.includes('tractor=t3')")
            page.wait_for_selector(ready.format("passes") + " [data-testid=pass-row]")
            assert page.locator("[data-testid=pass-row] [data-testid=tractor]").all_inner_texts() == ["t3", "t3"]
            # a t1 pass: its charts from the office's synced copy of its recording
            t1_pass = json.loads(urllib.request.urlopen(base + "/api/v1/passes?tractor=t1").read())["passes"][0]
            page.goto(base + f"/#/pass/{t1_pass['id']}")
            page.wait_for_selector(ready.format("pass") + " [data-testid=chart-draught]")
            assert page.locator("[data-testid=no-series]").count() == 0
            _shot(page, "pass")
            # the field: its boundary's area and seasons in the list, the boundary on its map
            page.goto(base + "/#/")
            page.wait_for_selector(ready.format("fields") + " [data-testid=field][data-field='long-acre']")
            card = page.locator("[data-testid=field][data-field='long-acre']")
            assert "ha (boundary)" in card.locator("[data-testid=field-area]").inner_text()
            assert card.locator("[data-testid=field-seasons]").inner_text() == "2026 (3), 2027 (2)"
            card.click()
            page.wait_for_selector(ready.format("field") + " [data-testid=map][data-boundary='1'][data-layer]")
            _shot(page, "field")
            # the two seasons: the difference map
            page.click("[data-testid=compare-seasons]")
            page.wait_for_selector(ready.format("compare") + " [data-testid=diff-map][data-squares]")
            page.wait_for_function(
                "() => +document.querySelector('[data-testid=diff-map]').dataset.squares > 0")
            stats = page.inner_text("[data-testid=diff-stats]")
            assert "season 2026 → season 2027" in stats and "their combined error" in stats, stats
            _shot(page, "seasons")
            browser.close()
    finally:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    web = [u for u in urls if urlsplit(u).scheme.startswith("http")]
    assert web and all(urlsplit(u).netloc == f"127.0.0.1:{port}" for u in web)

