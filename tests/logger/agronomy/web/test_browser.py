"""The page in a real browser: Playwright driving Debian's Chromium (headless)
against the web app served in a process of its own on a loopback port, over a
database the recorder wrote. Skipped, saying why, where Chromium is missing.

The walk: pick the field, switch layers, read a cell's tooltip, open a pass
(its charts and summary), compare two passes (summaries and a difference
map), download a GeoPackage and read it back with GDAL, on a desktop and on a
10-inch tablet both ways up; screenshots along the way. Every request the
page makes must go to the server's own loopback address.

A second test records with ``tlog record`` (its own process) into the
database the page is reading, and checks that the recorder was never blocked
or disturbed: every request answered, the recorder's passes written, the
database intact and equal to a reindex of the file.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
import urllib.error
import urllib.request
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from types import SimpleNamespace
from typing import Any
from urllib.parse import urlsplit

import pytest

#: a long file: the test command starts it first (tests/conftest.py)
pytestmark = pytest.mark.slow

CHROMIUM_ARGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-component-update",
                 "--disable-sync", "--disable-quic", "--no-first-run"]  # fmt: skip
FIELD = "north-7"
BIN = Path(sys.executable).parent


def _chromium() -> str:
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        pytest.skip("the playwright package is not installed (it is in tlog's dev dependencies)")
    for p in ("/usr/bin/chromium", "/usr/bin/chromium-browser"):
        if Path(p).exists():
            return p
    w = shutil.which("chromium")
    if w is None:
        pytest.skip("Chromium is not installed (Debian: apt-get install chromium, as .ci/run does)")
    return w


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _serve_cmd(db: Path, recordings: Path, port: int, *extra: str) -> list[str]:
    return [str(BIN / "tlog"), "serve", "--db", str(db), "--recordings", str(recordings),
            "--listen", f"127.0.0.1:{port}", *extra]  # fmt: skip


@contextmanager
def serving(db: Path, recordings: Path, *extra: str) -> Iterator[str]:
    """The web app in a process of its own on a free loopback port: its base URL; stopped at the end."""
    port = _free_port()
    proc = subprocess.Popen(_serve_cmd(db, recordings, port, *extra), stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)  # fmt: skip
    base = f"http://127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + 30
        while True:
            if proc.poll() is not None:
                raise AssertionError(f"the server exited: {proc.stdout.read() if proc.stdout else ''}")
            try:
                with urllib.request.urlopen(base + "/api/v1/info", timeout=2) as r:
                    if r.status == 200:
                        break
            except urllib.error.HTTPError as e:
                e.close()
                if e.code == 401:  # a token server: up
                    break
            except OSError:
                pass
            if time.monotonic() > deadline:
                raise AssertionError("the server did not answer within 30 s")
            time.sleep(0.2)
        yield base
    finally:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def _tlog_record(out: Path, db: Path, duration_s: float, *extra: str) -> subprocess.Popen[str]:
    args = [str(BIN / "tlog"), "record", "--out", str(out), "--db", str(db), "--duration", str(duration_s),
            "--speed", "4", "--passes", "1", "--length", "60", "--no-display", "--no-fsync", "--no-info",
            "--min-free", "0", "--field", FIELD, *extra]  # fmt: skip
    return subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory, preset: Any) -> SimpleNamespace:
    """A fresh database: one session recorded by `tlog record` (a 60 m pass), and a second session of three
    passes on the same field (the offline simulator through the recorder, which is quicker), its first on the
    same line as the recorded one, so two passes cover the same ground."""
    from fieldsim import FieldSpec, SimSpec
    from logger.agronomy.feed import open_summary_log
    from logger.offline.simfile import write_simulated_recording
    from logger.runtime.record import RecordOptions
    from storage.mcap_io import WriterOptions

    _chromium()
    root = tmp_path_factory.mktemp("web-browser")
    out, db = root / "recordings", root / "recordings" / "tlog.sqlite"
    p = _tlog_record(out, db, 60)
    log, _ = p.communicate(timeout=240)
    assert p.returncode == 0, log
    # both start at the simulator's epoch: another name prefix, or the second file would replace the first
    opts = RecordOptions(out, writer=WriterOptions(fsync=False), min_free_bytes=0, field_name=FIELD, db=str(db),
                         prefix="tlog_again", summary_log=open_summary_log)  # fmt: skip
    s = write_simulated_recording(preset, SimSpec(seed=1, field=FieldSpec(passes=3, length_m=60.0)), 170.0, opts)
    assert not s.error and not s.db_error and s.passes == 3
    return SimpleNamespace(root=root, out=out, db=db)


class Requests:
    """Every URL a page asks for."""

    def __init__(self) -> None:
        self.urls: list[str] = []

    def __call__(self, req: Any) -> None:
        self.urls.append(req.url)

    def outside(self, base: str) -> list[str]:
        own = urlsplit(base).netloc
        return [
            u for u in self.urls if urlsplit(u).scheme not in ("data", "blob", "about") and urlsplit(u).netloc != own
        ]


def _launch(p: Any) -> Any:
    return p.chromium.launch(executable_path=_chromium(), args=CHROMIUM_ARGS, headless=True)


def _ready(page: Any, route: str) -> None:
    """Wait for the page's view (fields, field, passes, pass, compare) to be drawn."""
    page.wait_for_selector(f"main[data-ready='1'][data-route='{route}']", timeout=20_000)


def _cell_point(page: Any) -> dict[str, float] | None:
    """Screen point a quarter of the implement's width off a cell's centre line (the pass outline runs there)."""
    return page.evaluate("""() => {
      const m = window.tlogMap; let pt = null;
      m.eachLayer(l => {
        if (pt || !l.feature || l.feature.geometry.type !== 'Polygon') return;
        const r = l.feature.geometry.coordinates[0];
        const c = l.getBounds().getCenter();
        const lat = (c.lat + (r[0][1] + r[1][1]) / 2) / 2, lng = (c.lng + (r[0][0] + r[1][0]) / 2) / 2;
        pt = m.latLngToContainerPoint([lat, lng]);
      });
      if (!pt) return null;
      const b = m.getContainer().getBoundingClientRect();
      return {x: b.left + pt.x, y: b.top + pt.y};
    }""")


def _save_screenshot(page: Any, tmp: Path, name: str, publish: bool = False) -> Path:
    """A screenshot; the README's (``publish``) also copied as a small PNG (256 colours) into
    $TLOG_WEB_SCREENSHOTS when that is set (docs/ is where the README takes them from)."""
    from PIL import Image

    p = tmp / f"{name}.png"
    page.screenshot(path=str(p))
    img = Image.open(p)
    assert img.size[0] >= 800 and len(img.convert("RGB").getcolors(1 << 20) or []) > 50, "a blank screenshot"
    dest = os.environ.get("TLOG_WEB_SCREENSHOTS")
    if dest and publish:
        small = img.convert("RGB").quantize(colors=256, method=Image.Quantize.MEDIANCUT)
        small.save(Path(dest) / f"tlog-serve-{name}.png", optimize=True)
    return p


def test_the_walk_field_layers_pass_compare_download_on_desktop_and_tablet(
    recorded: SimpleNamespace, tmp_path: Path
) -> None:
    import pyogrio
    from playwright.sync_api import sync_playwright

    with serving(recorded.db, recorded.out) as base, sync_playwright() as p:
        browser = _launch(p)
        reqs = Requests()
        errors: list[str] = []
        ctx = browser.new_context(viewport={"width": 1280, "height": 800}, accept_downloads=True)
        page = ctx.new_page()
        page.on("request", reqs)
        page.on("pageerror", lambda e: errors.append(str(e)))
        page.goto(base + "/")
        _ready(page, "fields")

        # the field list; pick the field
        page.click(f"[data-testid=field][data-field='{FIELD}']")
        _ready(page, "field")
        page.wait_for_selector("[data-testid=map][data-layer='soil-resistance']")
        n_cells = int(page.get_attribute("[data-testid=map]", "data-cells") or 0)
        assert n_cells > 10
        assert "kN" in page.inner_text("[data-testid=legend]")
        assert page.is_visible("[data-testid=north-arrow]")
        assert page.inner_text(".leaflet-control-scale-line").strip().endswith("m")
        # layers the cells have not got are greyed out, saying why (the zones are a surface only)
        zones = page.locator("[data-testid=layer-zones]")
        assert zones.get_attribute("data-available") == "0" and "surface" in (zones.get_attribute("title") or "")
        assert page.locator("[data-testid=layer-zones] input").is_disabled()
        # switch layers
        for layer, unit in (("depth", "mm"), ("slip", "%"), ("draught", "kN")):
            page.click(f"[data-testid=layer-{layer}]")
            page.wait_for_selector(f"[data-testid=map][data-layer='{layer}']")
            assert unit in page.inner_text("[data-testid=legend]")
        # a cell's tooltip: its value and its confidence (samples)
        pt = _cell_point(page)
        assert pt is not None
        page.mouse.move(pt["x"] - 30, pt["y"] - 30)
        page.mouse.move(pt["x"], pt["y"], steps=5)
        tip = page.wait_for_selector(".leaflet-tooltip.cell-tip", timeout=5000)
        assert "kN" in tip.inner_text() and "samples" in tip.inner_text()
        _save_screenshot(page, tmp_path, "field", publish=True)

        # the surfaces: micro-relief and the zones, made by the server from the field's recordings
        page.click("[data-testid=show-surface]")
        page.click("[data-testid=layer-micro-relief]")
        page.wait_for_selector("[data-testid=map][data-show=surface][data-layer='micro-relief']", timeout=60_000)
        assert int(page.get_attribute("[data-testid=map]", "data-cells") or 0) > 20
        assert "mm" in page.inner_text("[data-testid=legend]")
        assert "kriging" in page.inner_text("[data-testid=map-status]").lower() or "IDW" in page.inner_text(
            "[data-testid=map-status]"
        )
        page.click("[data-testid=layer-zones]")
        page.wait_for_selector("[data-testid=map][data-show=surface][data-layer='zones']")
        assert "zone 1" in page.inner_text("[data-testid=legend]")
        assert page.locator("[data-testid=layer-draught] input").is_disabled()  # cells only
        _save_screenshot(page, tmp_path, "zones")
        page.click("[data-testid=show-cells]")
        page.wait_for_selector("[data-testid=map][data-show=cells]")

        # download the field's maps as a GeoPackage and read it back with GDAL
        with page.expect_download() as dl:
            page.click("[data-testid=downloads-field] [data-testid=download-gpkg]")
        gpkg = tmp_path / "field.gpkg"
        dl.value.save_as(gpkg)
        layers = dict(pyogrio.list_layers(gpkg).tolist())
        assert {"cells", "surface_points", "zones"} <= set(layers)
        assert pyogrio.read_info(gpkg, layer="surface_points")["features"] > 20
        # and the passes' cells from the database
        with page.expect_download() as dl:
            page.click("[data-testid=download-cells-gpkg]")
        dl.value.save_as(tmp_path / "cells.gpkg")
        cells_layers = dict(pyogrio.list_layers(tmp_path / "cells.gpkg").tolist())
        assert cells_layers == {"cells": "Polygon", "passes": "LineString"}
        assert pyogrio.read_info(tmp_path / "cells.gpkg", layer="cells")["features"] >= n_cells
        assert pyogrio.read_info(tmp_path / "cells.gpkg", layer="passes")["features"] == 4

        # open a pass from the field's table: charts and summary
        rows = page.locator("[data-testid=pass-row]")
        assert rows.count() == 4
        # oldest first: the recorded pass and the second session's first, on the same line (both at 06:00 UTC)
        first_id, second_id = (int(rows.nth(i).get_attribute("data-id") or 0) for i in range(2))
        rows.nth(0).click()
        _ready(page, "pass")
        for chart in ("depth", "draught", "slip", "fuel"):
            d = page.locator(f"[data-testid=chart-{chart}] path[data-role=line]").first.get_attribute("d") or ""
            assert d.count("L") > 50, f"the {chart} chart has no line"
        assert page.locator("[data-testid=chart-depth] path[data-role=band]").get_attribute("d")
        summary = page.inner_text("[data-testid=summary]")
        assert "work mode" in summary and "tlog" in summary  # the hitch, from the recording's metadata
        _save_screenshot(page, tmp_path, "pass", publish=True)
        page.click("[data-testid=pick-this]")

        # pick the second in the pass table, compare the two
        page.goto(base + "/#/passes")
        _ready(page, "passes")
        page.check(f"[data-testid=pick-{second_id}]")
        page.click("[data-testid=compare-picked]")
        _ready(page, "compare")
        table = page.inner_text("[data-testid=compare-table]")
        assert f"pass {first_id}" in table and f"pass {second_id}" in table and "draught Fx mean" in table
        page.wait_for_function("document.querySelector('[data-testid=diff-map]').dataset.squares > 0")
        assert "squares both cover" in page.inner_text("[data-testid=diff-stats]")
        _save_screenshot(page, tmp_path, "compare")

        # the pass table sorts like the API
        page.goto(base + "/#/passes")
        _ready(page, "passes")
        page.click("th[data-sort=fx_kn_mean]")
        page.click("th[data-sort=fx_kn_mean]")
        page.wait_for_selector("th.sorted.desc[data-sort=fx_kn_mean]")
        api = json.load(urllib.request.urlopen(base + "/api/v1/passes?sort=fx_kn_mean&order=desc"))
        shown = [int(r.get_attribute("data-id") or 0) for r in page.locator("[data-testid=pass-row]").all()]
        assert shown == [r["id"] for r in api["passes"]]
        ctx.close()

        # a 10-inch tablet, both ways up: the map and its panel fit, nothing scrolls sideways
        for w, h in ((1280, 800), (800, 1280)):
            tab = browser.new_context(viewport={"width": w, "height": h}, has_touch=True, is_mobile=True)
            tp = tab.new_page()
            tp.on("request", reqs)
            tp.goto(base + "/#/field/1")
            _ready(tp, "field")
            tp.wait_for_selector("[data-testid=map][data-layer]")
            box = tp.locator("[data-testid=map]").bounding_box()
            assert box is not None and box["height"] >= 300 and box["width"] >= 0.5 * w
            assert tp.evaluate("document.documentElement.scrollWidth") <= w + 1
            tp.tap("[data-testid=layer-depth]")
            tp.wait_for_selector("[data-testid=map][data-layer='depth']")
            tab.close()
        browser.close()
    assert not errors, errors
    assert reqs.urls and not reqs.outside(base), reqs.outside(base)


def test_behind_a_token_the_page_signs_in_and_then_works(recorded: SimpleNamespace) -> None:
    from playwright.sync_api import sync_playwright

    token = "browser-test-token-0123456789"
    with serving(recorded.db, recorded.out, "--token", token) as base, sync_playwright() as p:
        browser = _launch(p)
        page = browser.new_page()
        reqs = Requests()
        page.on("request", reqs)
        r = page.goto(base + "/")
        assert r is not None and r.status == 401 and page.is_visible("input#token")
        page.fill("input#token", "not-the-token-at-all")
        page.click("button[type=submit]")
        assert "not this server's token" in page.inner_text("body")
        page.fill("input#token", token)
        page.click("button[type=submit]")
        _ready(page, "fields")
        assert not page.is_visible("#banner")
        page.click(f"[data-testid=field][data-field='{FIELD}']")
        page.wait_for_selector("[data-testid=map][data-layer='soil-resistance']")
        with page.expect_download() as dl:
            page.click("[data-testid=download-geojson]")
        assert dl.value.failure() is None
        browser.close()
    assert not reqs.outside(base)


def test_recording_while_the_page_is_used_never_blocks_or_corrupts_the_writer(tmp_path: Path) -> None:
    from playwright.sync_api import sync_playwright
    from sqlalchemy import text

    from logger.agronomy.reindex import reindex
    from storage import summary_db as sdb

    _chromium()
    out = tmp_path / "recordings"
    db = out / "tlog.sqlite"
    out.mkdir()
    sdb.open_db(db).dispose()  # the recorder's schema, no passes yet: what the server opens
    statuses: list[int] = []
    stop = threading.Event()
    with serving(db, out) as base:

        def hammer() -> None:  # a second reader besides the page: the pass list and a layer, over and over
            while not stop.is_set():
                for u in ("/api/v1/passes", "/api/v1/fields", "/api/v1/fields/1/layers/depth"):
                    try:
                        with urllib.request.urlopen(base + u, timeout=10) as r:
                            statuses.append(r.status)
                    except urllib.error.HTTPError as e:
                        statuses.append(e.code)

        rec = _tlog_record(out, db, 35)
        t = threading.Thread(target=hammer)
        t.start()
        with sync_playwright() as p:
            browser = _launch(p)
            page = browser.new_page()
            errors: list[str] = []
            page.on("pageerror", lambda e: errors.append(str(e)))
            page_loads = 0
            while rec.poll() is None:
                page.goto(base + f"/?load={page_loads}#/passes")  # a new document each time
                _ready(page, "passes")
                page_loads += 1
                assert not page.is_visible("#banner"), page.inner_text("#banner")
            log = rec.stdout.read() if rec.stdout else ""
            stop.set()
            t.join()
            # after the recording: the field and its pass are on the page
            page.goto(base + "/")
            _ready(page, "fields")
            page.wait_for_selector(f"[data-testid=field][data-field='{FIELD}']")
            browser.close()
    assert rec.returncode == 0, log
    assert "summary database" not in log.lower() or "error" not in log.lower(), log
    assert page_loads >= 3 and len(statuses) > 50
    # the field did not exist at first (404) until the recorder's pass came in; never a 5xx
    assert set(statuses) <= {200, 404} and statuses[-1] == 200, sorted(set(statuses))
    assert not errors, errors
    engine = sdb.open_db(db)
    with engine.connect() as c:
        assert c.execute(text("PRAGMA integrity_check")).scalar() == "ok"
    live = sdb.dump(engine)
    assert len(live["pass"]) >= 1
    # the rows the recorder wrote beside the readers are those a reindex of its file gives
    again = tmp_path / "again.sqlite"
    reindex(sdb.open_db(again), sorted(out.glob("*.mcap")), 5.0)
    rebuilt = sdb.dump(sdb.open_db(again))
    assert [r[1:] for r in rebuilt["pass"]] == [r[1:] for r in live["pass"]]
    assert len(rebuilt["cell"]) == len(live["cell"])
