"""Passes of a simulated field: found where the simulator drove them,
summaries that agree with the MCAP, live rows equal to reindexed ones, maps
that find the compacted patches; bad input kept apart with a clear message."""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from typer.testing import CliRunner

import schemas
from fieldsim import TractorSim
from logger.agronomy.reindex import reindex
from logger.cli import app
from processing.control import band_mm
from processing.geo import to_local
from schemas import pb
from storage import summary_db as db
from storage.mcap_scan import ScanReport, scan

#: a long file: the test command starts it first (tests/conftest.py)
pytestmark = pytest.mark.slow

runner = CliRunner()


def _local(spec: Any, lat: float, lon: float) -> tuple[float, float]:
    f = spec.field
    e, n = to_local(lat, lon, f.origin_lat_deg, f.origin_lon_deg)
    return float(e), float(n)


def test_every_simulated_pass_is_found_within_2_m_and_none_invented(sim_season: Any) -> None:
    f = sim_season.spec.field
    rows = db.list_passes(db.open_db(sim_season.db))
    assert len(rows) == f.passes
    for i, r in enumerate(rows):
        y = i * f.spacing_m
        x0, x1 = (0.0, f.length_m) if i % 2 == 0 else (f.length_m, 0.0)
        sx, sy = _local(sim_season.spec, r["start_lat_deg"], r["start_lon_deg"])
        ex, ey = _local(sim_season.spec, r["end_lat_deg"], r["end_lon_deg"])
        # work starts where the tine has dropped to its depth, 2-3 s after the lowering point at x0 (the
        # simulator's tine reaches half its depth 2.8-3.2 m in: tests/processing/test_passes.py checks the
        # tracker against that truth within 2 m); it ends within 2.5 m of the raising point
        into = (sx - x0) if i % 2 == 0 else (x0 - sx)
        assert 0.5 < into < 5.0 and abs(sy - y) < 1.0, (i, sx, sy)
        assert math.hypot(ex - x1, ey - y) < 2.5, (i, ex, ey)  # 2.2 m at most here: see tests/processing
        assert r["ended_by"] == "raised"
        assert abs(r["distance_m"] - f.length_m) < 3.0
    # the second pass had a lift over an obstacle: still one pass, with its full length
    assert rows[1]["distance_m"] > f.length_m - 3.0


def _decoded(files: list[Path]) -> dict[str, list[tuple[int, Any]]]:
    out: dict[str, list[tuple[int, Any]]] = {"derived": [], "pots": [], "gnss": [], "event": []}
    types = {"derived/state": ("derived", pb.DerivedState), "pots/data": ("pots", pb.Potentiometers),
             "gnss/data": ("gnss", pb.GnssFix)}  # fmt: skip
    for f in files:
        rep = ScanReport(str(f))
        for m in scan(f, rep):
            topic = rep.channels[m.channel_id].topic
            if "/event/" in topic:
                out["event"].append((m.log_time_ns, pb.Event.FromString(m.data)))
            for suffix, (name, cls) in types.items():
                if topic.endswith(suffix):
                    out[name].append((m.log_time_ns, cls.FromString(m.data)))
    return out


def test_every_summary_value_agrees_with_the_mcap(sim_season: Any, preset: Any) -> None:
    msgs = _decoded(sim_season.files)
    # the controller's clock onto the recording's: log time minus sample time of the first potentiometer block
    lt0, p0 = msgs["pots"][0]
    off = lt0 - p0.header.t0_ns
    t = np.array([m.t_ns for _lt, m in msgs["derived"]], dtype=np.int64) + off
    col = {k: np.array([getattr(m, k) for _lt, m in msgs["derived"]], dtype=np.float64)
           for k in ("dzr_kn", "dzf_kn", "aid_mm", "iid_mm", "fx_kn", "fy_kn", "speed_m_s", "fuel_l_h", "dbp_kw",
                     "depth_mm", "slip_front", "slip_rear", "pde", "set_depth_mm")}  # fmt: skip
    modes = np.array([m.work_mode for _lt, m in msgs["derived"]])
    dt = np.minimum(np.diff(t, prepend=t[0]) / 1e9, 0.5)
    width = preset.implement.width_m
    rows = db.list_passes(db.open_db(sim_season.db))
    for r in rows:
        sel = (t >= r["t_start_ns"]) & (t <= r["t_end_ns"])
        w = dt[sel].copy()
        w[0] = 0.0
        assert sel.sum() == r["samples"]
        for k in ("dzr_kn", "dzf_kn", "aid_mm", "iid_mm", "fx_kn", "fy_kn"):
            v = col[k][sel]
            assert r[f"{k}_mean"] == pytest.approx(v.mean(), rel=1e-9)
            assert r[f"{k}_max"] == pytest.approx(v.max(), rel=1e-12)
            assert r[f"{k}_min"] == pytest.approx(v.min(), rel=1e-12)
            assert r[f"{k}_std"] == pytest.approx(v.std(ddof=1), rel=1e-9)
        dist = float(np.sum(col["speed_m_s"][sel] * w))
        assert r["distance_m"] == pytest.approx(dist, rel=1e-9)
        assert r["duration_s"] == pytest.approx((r["t_end_ns"] - r["t_start_ns"]) / 1e9)
        assert r["area_ha"] == pytest.approx(dist * width / 1e4, rel=1e-9)
        fuel = float(np.sum(col["fuel_l_h"][sel] * w)) / 3600
        assert r["fuel_l"] == pytest.approx(fuel, rel=1e-9)
        assert r["fuel_l_ha"] == pytest.approx(fuel / (dist * width / 1e4), rel=1e-9)
        energy = float(np.sum(col["dbp_kw"][sel] * w)) / 3600
        assert r["drawbar_energy_kwh"] == pytest.approx(energy, rel=1e-9)
        assert r["drawbar_kwh_l"] == pytest.approx(energy / fuel, rel=1e-9)
        for k in ("dbp_kw", "pde", "slip_front", "slip_rear", "depth_mm"):
            v = col[k][sel]
            key = f"{k}_mean" if k != "depth_mm" else "depth_mm_mean"
            assert r[key] == pytest.approx(np.nanmean(v), rel=1e-9)
        assert r["work_rate_ha_h"] == pytest.approx((dist * width / 1e4) / (r["duration_s"] / 3600), rel=1e-9)
        assert r["speed_mean_m_s"] == pytest.approx(dist / r["duration_s"], rel=1e-9)
        assert r["specific_draught_kn_m"] == pytest.approx(col["fx_kn"][sel].mean() / width, rel=1e-9)
        lo, hi = band_mm(r["work_mode"], r["set_depth_mm"])
        d = col["depth_mm"][sel]
        inside = (d >= lo) & (d <= hi)
        assert r["in_band_share"] == pytest.approx(float(np.sum((col["speed_m_s"][sel] * w)[inside])) / dist, rel=1e-9)
        assert r["work_mode"] == modes[sel][0] == preset.control.work_mode
        assert r["set_depth_mm"] == preset.control.set_depth_mm
        # faults: the controller's raised faults in the pass (the rough simulated field trips the depth
        # wheel's plausibility check now and then, as the study's plot B1P3 would have), none invented
        raised = [e.t_ns + off for _lt, e in msgs["event"] if e.kind == pb.FAULT_RAISED]
        assert r["faults"] == sum(1 for ft in raised if r["t_start_ns"] <= ft <= r["t_end_ns"])
        # only the depth wheel's: against the prediction, and once its own rate check (a landing wheel)
        assert {e.channel for _lt, e in msgs["event"] if e.kind == pb.FAULT_RAISED} <= {"AID_PLAUSIBILITY", "AID"}
        assert r["samples_missing"] == 0
        # positions: the GNSS fix nearest in time is within a few cm of the interpolated start
        g_off = msgs["gnss"][0][0] - msgs["gnss"][0][1].header.t0_ns
        gt = np.array([m.header.t0_ns for _lt, m in msgs["gnss"]]) + g_off
        k = int(np.argmin(np.abs(gt - r["t_start_ns"])))
        g = msgs["gnss"][k][1]
        assert abs(g.lat_deg - r["start_lat_deg"]) < 1e-6 and abs(g.lon_deg - r["start_lon_deg"]) < 2e-6
    cells = db.cells_for(db.open_db(sim_season.db), [r["id"] for r in rows])
    by_pass: dict[int, float] = {}
    for pid, length in zip(cells["pass_id"], cells["length_m"], strict=True):
        by_pass[pid] = by_pass.get(pid, 0.0) + length
    for r in rows:
        assert by_pass[r["id"]] == pytest.approx(r["distance_m"], rel=1e-9)
    # the index's depth (processing.maps.depth's rule): never raw IID, each cell saying which it took
    src = set(cells["depth_source"])
    assert src <= {"depth-wheel", "estimator", "iid-compliance", "mixed", ""} and "depth-wheel" in src, src


def test_live_rows_equal_reindexed_rows_and_reindex_twice_changes_nothing(sim_season: Any, tmp_path: Path) -> None:
    live = db.dump(db.open_db(sim_season.db))
    e = db.open_db(tmp_path / "re.sqlite")
    rep = reindex(e, sim_season.files)
    assert not any(f.error or f.warnings for f in rep.files)
    assert db.dump(e) == live
    again = reindex(e, list(reversed(sim_season.files)))  # the order given does not matter
    assert again.counts.unchanged == len(live["pass"]) and again.counts.inserted == again.counts.updated == 0
    assert db.dump(e) == live
    # reindexing into the live database itself changes nothing either
    reindex(db.open_db(sim_season.db), sim_season.files)
    assert db.dump(db.open_db(sim_season.db)) == live


def test_reindex_into_postgresql_gives_the_same_rows(sim_season: Any, pg_url: str) -> None:
    e = db.open_db(pg_url)
    reindex(e, sim_season.files)
    reindex(e, sim_season.files)
    pg, lite = db.dump(e), db.dump(db.open_db(sim_season.db))
    for table in lite:
        assert len(pg[table]) == len(lite[table])
        for a, b in zip(pg[table], lite[table], strict=True):
            assert _same_row(a, b), table


def _same_row(a: tuple[Any, ...], b: tuple[Any, ...]) -> bool:
    for x, y in zip(a, b, strict=True):
        if isinstance(x, float) and isinstance(y, float):
            if not (x == y or (math.isnan(x) and math.isnan(y))):
                return False
        elif x != y:
            return False
    return True


def test_the_soil_resistance_layer_finds_the_compacted_patches(sim_season: Any, preset: Any) -> None:
    e = db.open_db(sim_season.db)
    rows = db.list_passes(e)
    c = db.cells_for(e, [r["id"] for r in rows])
    sr = np.array(c["soil_resistance_kn"], dtype=np.float64)
    lat = (np.array(c["lat0_deg"]) + np.array(c["lat1_deg"])) / 2
    lon = (np.array(c["lon0_deg"]) + np.array(c["lon1_deg"])) / 2
    f = sim_season.spec.field
    x, y = to_local(lat, lon, f.origin_lat_deg, f.origin_lon_deg)
    field = TractorSim(preset, sim_season.spec).field
    # inside a patch: where the compaction adds a fifth or more to the soil's resistance
    d2 = np.subtract.outer(x, field.patches[:, 0]) ** 2 + np.subtract.outer(y, field.patches[:, 1]) ** 2
    added = np.exp(-d2 / (2 * field.soil.patch_radius_m**2)) @ field.patch_gain
    inside = added >= 0.2
    assert inside.sum() >= 6, "the test field has cells on its compacted patches"
    p80 = np.nanpercentile(sr, 80)
    ok = np.isfinite(sr)
    # cells are placed where the tine worked (the simulator's soil is felt there): four in five of the
    # cells on a patch are among the field's hardest fifth (81 % on this field since the refitted tine of
    # issue 24, 13 of 15 before; its truth ranks all there: the independent soil's depth exponent, the
    # tine's compliance and its depth spread blur single cells)
    assert np.mean(sr[inside & ok] > p80) >= 0.8, (sr[inside], p80)
    # and the index follows the simulator's soil over the field, cell by cell (r = 0.81 here; the
    # export's surfaces, smoothed over neighbours, are held to r >= 0.8: tests/logger/cli/test_export.py)
    k = field.resistance(x, y)
    assert np.corrcoef(k[ok], sr[ok])[0, 1] > 0.75


def test_cli_lists_shows_and_compares_passes(sim_season: Any) -> None:
    dbp = str(sim_season.db)
    r = runner.invoke(app, ["passes", "list", "--db", dbp])
    assert r.exit_code == 0, r.output
    assert "long-acre" in r.output and "4 pass(es)" in r.output
    r = runner.invoke(app, ["passes", "list", "--db", dbp, "--format", "json", "--field", "long-acre"])
    rows = json.loads(r.output)
    assert [x["number"] for x in rows] == [1, 2, 3, 4]
    r = runner.invoke(app, ["passes", "list", "--db", dbp, "--format", "csv", "--field", "elsewhere"])
    assert r.exit_code == 0 and r.output == ""
    r = runner.invoke(app, ["passes", "list", "--db", dbp, "--format", "csv", "--since", "2026-06-01T06:02"])
    assert r.exit_code == 0 and 0 < len(r.output.strip().splitlines()) - 1 < 4
    r = runner.invoke(app, ["passes", "list", "--db", dbp, "--mode", "fuel", "--format", "json"])
    assert json.loads(r.output) == []
    r = runner.invoke(app, ["passes", "show", str(rows[0]["id"]), "--db", dbp])
    assert r.exit_code == 0 and "δZR kN std" in r.output and "long-acre" in r.output
    r = runner.invoke(app, ["passes", "compare", str(rows[0]["id"]), str(rows[1]["id"]), "--db", dbp])
    assert r.exit_code == 0 and f"pass {rows[1]['id']}" in r.output
    r = runner.invoke(app, ["passes", "show", "999", "--db", dbp])
    assert r.exit_code == 1 and "no pass 999" in r.output
    r = runner.invoke(app, ["passes", "list", "--db", str(sim_season.dir / "absent.sqlite")])
    assert r.exit_code == 1 and "no summary database" in r.output
    r = runner.invoke(app, ["passes", "list", "--db", dbp, "--since", "last tuesday"])
    assert r.exit_code == 2


def test_map_exports_read_by_gdal_html_offline_and_png(sim_season: Any, tmp_path: Path) -> None:
    pyogrio = pytest.importorskip("pyogrio")
    dbp = str(sim_season.db)
    e = db.open_db(sim_season.db)
    n_cells = len(db.cells_for(e, [r["id"] for r in db.list_passes(e)])["pass_id"])
    gj = tmp_path / "m.geojson"
    r = runner.invoke(app, ["map", "--db", dbp, "--field", "long-acre", "--layer", "soil-resistance", "--out", str(gj)])
    assert r.exit_code == 0, r.output
    info = pyogrio.read_info(gj)
    assert info["features"] == n_cells and info["geometry_type"] == "Polygon" and info["crs"] == "EPSG:4326"
    assert {"soil_resistance_kn", "depth_mm", "alt_m", "roughness_mm", "value", "pass_number"} <= set(info["fields"])
    # each cell's confidence goes with it
    assert {"kept_samples", "resistance_sd_kn", "depth_source", "fix_quality", "rtk_share", "faults_seen",
            "confidence"} <= set(info["fields"])  # fmt: skip
    _meta, _fids, _geom, fields = pyogrio.raw.read(gj, columns=["value", "soil_resistance_kn"])
    assert np.allclose(fields[0], fields[1], equal_nan=True)
    f = sim_season.spec.field
    lon0, lat0, lon1, lat1 = info["total_bounds"]
    x0, y0 = to_local(lat0, lon0, f.origin_lat_deg, f.origin_lon_deg)
    x1, y1 = to_local(lat1, lon1, f.origin_lat_deg, f.origin_lon_deg)
    assert -3 < x0 < 3 and f.length_m - 3 < x1 < f.length_m + 3
    assert -3 < y0 < 0 and (f.passes - 1) * f.spacing_m < y1 < f.passes * f.spacing_m
    first = json.loads(gj.read_text())["features"][0]
    ring = np.array(first["geometry"]["coordinates"][0])
    assert (ring[0] == ring[-1]).all() and len(ring) == 5
    area2 = np.sum(ring[:-1, 0] * ring[1:, 1] - ring[1:, 0] * ring[:-1, 1])
    assert area2 > 0  # counter-clockwise, as RFC 7946 wants
    html_out = tmp_path / "m.html"
    r = runner.invoke(app, ["map", "--db", dbp, "--layer", "depth-error", "--out", str(html_out)])
    assert r.exit_code == 0, r.output
    page = html_out.read_text()
    assert page.count("<path ") == n_cells and "legend" in page
    # and in the page's tooltip
    data = json.loads(page.split("const D=", 1)[1].split(";\n", 1)[0])
    assert len(data["conf"]) == n_cells and set(data["conf"]) <= {"high", "medium", "low"}
    assert "confidence " in page and len(data["kept"]) == len(data["src"]) == len(data["rtk"]) == n_cells
    assert "src=" not in page and "<link" not in page and "https://" not in page  # nothing fetched
    png = tmp_path / "m.png"
    r = runner.invoke(app, ["map", "--db", dbp, "--layer", "altitude", "--pass", "1", "--out", str(png)])
    assert r.exit_code == 0, r.output
    from PIL import Image

    with Image.open(png) as im:
        assert im.format == "PNG" and im.size[0] == 1600
        assert len(im.getcolors(1 << 16) or []) > 10  # coloured cells, not a blank page
    r = runner.invoke(app, ["map", "--db", dbp, "--layer", "colour", "--out", str(png)])
    assert r.exit_code == 2 and "layers are" in r.output
    r = runner.invoke(app, ["map", "--db", dbp, "--out", str(tmp_path / "m.pdf")])
    assert r.exit_code == 2


def test_a_cut_off_file_keeps_its_complete_passes(sim_season: Any, tmp_path: Path) -> None:
    src = sim_season.files[-1]
    cut = tmp_path / src.name
    data = src.read_bytes()
    cut.write_bytes(data[: len(data) * 2 // 3])
    files = [*sim_season.files[:-1], cut]
    r = runner.invoke(app, ["reindex", "--db", str(tmp_path / "c.sqlite"), "--quiet", *map(str, files)])
    assert r.exit_code == 0, r.output
    assert "cut off" in r.output and "everything before it was indexed" in r.output
    rows = db.list_passes(db.open_db(tmp_path / "c.sqlite"))
    live = db.list_passes(db.open_db(sim_season.db))
    assert 2 <= len(rows) <= len(live)
    for a, b in zip(rows[:-1], live, strict=False):
        assert a["t_start_ns"] == b["t_start_ns"] and a["fx_kn_mean"] == b["fx_kn_mean"]


def test_a_file_from_another_program_is_reported_and_the_rest_indexed(sim_season: Any, tmp_path: Path) -> None:
    from mcap.writer import Writer

    other = tmp_path / "other.mcap"
    with open(other, "wb") as fh:
        w = Writer(fh)
        w.start()
        sid = w.register_schema("pose", "jsonschema", b"{}")
        cid = w.register_channel("/robot/pose", "json", sid)
        for i in range(10):
            w.add_message(cid, i, b'{"x": 1}', i)
        w.finish()
    text = tmp_path / "notes.mcap"
    text.write_text("not a recording\n")
    args = ["reindex", "--db", str(tmp_path / "o.sqlite"), "--quiet", str(text), str(other)]
    args += [str(f) for f in sim_season.files]
    r = runner.invoke(app, args)
    assert r.exit_code == 1
    assert "not an MCAP file" in r.output and "notes.mcap" in r.output
    assert "other.mcap: not a tlog recording" in r.output
    assert len(db.list_passes(db.open_db(tmp_path / "o.sqlite"))) == 4


def _copy_without(files: list[Path], out: Path, suffix: str) -> None:
    """The recording's messages, metadata and attachments into one file, without the topics ending in ``suffix``."""
    from storage.mcap_io import McapWriter

    with McapWriter(out, fsync=False, schema_for=schemas.schema_for) as w:
        for f in files:
            rep = ScanReport(str(f))
            for m in scan(f, rep):
                ch = rep.channels[m.channel_id]
                if ch.topic.endswith(suffix):
                    continue
                if not w.messages_in_file:
                    for md in rep.metadata:
                        w.metadata(md.name, dict(md.metadata))
                    for a in rep.attachments:
                        w.attach(a.name, a.media_type, a.data, a.log_time)
                sch = rep.schemas[ch.schema_id]
                w.channel(ch.topic, sch.name, schema=(sch.encoding, sch.data))
                w.write(ch.topic, sch.name, m.data, m.log_time_ns, m.publish_time_ns, m.sequence)


def test_a_recording_without_derived_state_says_why_it_has_no_passes(sim_season: Any, tmp_path: Path) -> None:
    out = tmp_path / "raw-only.mcap"
    _copy_without(sim_season.files[:1], out, "derived/state")
    r = runner.invoke(app, ["reindex", "--db", str(tmp_path / "d.sqlite"), "--quiet", str(out)])
    assert r.exit_code == 0, r.output
    assert "no derived state" in r.output and "0 pass(es)" in r.output


def test_a_recording_without_gnss_gives_passes_without_a_map(sim_season: Any, tmp_path: Path) -> None:
    out = tmp_path / "nognss.mcap"
    _copy_without(sim_season.files, out, "gnss/data")
    dbp = tmp_path / "n.sqlite"
    r = runner.invoke(app, ["reindex", "--db", str(dbp), "--quiet", str(out)])
    assert r.exit_code == 0, r.output
    assert "no GNSS fix" in r.output
    rows = db.list_passes(db.open_db(dbp))
    assert len(rows) == 4
    assert all(math.isnan(x["start_lat_deg"]) and x["gnss_fixes"] == 0 for x in rows)
    assert all(math.isfinite(x["fx_kn_mean"]) for x in rows)
    r = runner.invoke(app, ["map", "--db", str(dbp), "--out", str(tmp_path / "n.geojson")])
    assert r.exit_code == 1 and "no GNSS position" in r.output and "nothing to map" in r.output


def test_tlog_record_writes_the_passes_live(record_sim: Any, tmp_path: Path) -> None:
    f = record_sim(tmp_path / "rec", 40.0, "--field", "test-strip")
    live_db = tmp_path / "rec" / "tlog.sqlite"
    live = db.dump(db.open_db(live_db))
    assert len(live["pass"]) == 1 and live["field"][0][1] == "test-strip"
    e = db.open_db(tmp_path / "re.sqlite")
    reindex(e, [f])
    assert db.dump(e) == live
    # the recorder's pass events are in the recording
    kinds = []
    rep = ScanReport(str(f))
    for m in scan(f, rep):
        if rep.channels[m.channel_id].topic.endswith("event/recorder"):
            kinds.append(pb.Event.FromString(m.data).kind)
    assert kinds[:1] == [pb.PASS_STARTED]
    shutil.rmtree(tmp_path / "rec")


def test_a_failing_database_never_stops_the_recording(preset: Any, tmp_path: Path) -> None:
    from sqlalchemy import text

    from fieldsim import FieldSpec, SimSpec
    from logger.agronomy.feed import open_summary_log
    from logger.offline.simfile import write_simulated_recording
    from logger.runtime.record import RecordOptions
    from storage.mcap_io import WriterOptions

    dbp = tmp_path / "broken.sqlite"
    with db.open_db(dbp).begin() as c:
        c.execute(text("DROP TABLE cell"))  # a damaged database: every pass write fails
    opts = RecordOptions(
        tmp_path,
        writer=WriterOptions(fsync=False, schema_for=schemas.schema_for),
        min_free_bytes=0,
        db=str(dbp),
        summary_log=open_summary_log,
    )
    s = write_simulated_recording(preset, SimSpec(seed=2, field=FieldSpec(passes=1, length_m=40.0)), 80.0, opts)
    assert not s.error and s.passes == 0
    assert "summary write(s) failed" in s.db_error and "tlog reindex" in s.db_error
    assert s.totals.written == s.totals.received > 0
    # the recording has everything: reindexed into a good database it gives the pass
    e = db.open_db(tmp_path / "good.sqlite")
    assert reindex(e, s.files).passes == 1


def test_a_long_list_is_aligned_text_with_every_pass(tmp_path: Path) -> None:
    import dataclasses

    from logger.cli.passes import RICH_ROWS
    from processing.passes import PassResult, PassSummary

    e = db.open_db(tmp_path / "many.sqlite")
    n = RICH_ROWS + 50
    fields = dataclasses.fields(PassSummary)
    base = {f.name: (0 if f.type == "int" else "" if f.type == "str" else 1.25) for f in fields}
    rec = db.RecordingInfo("/d/x.mcap", "s", 0, field="big")
    with db.transaction(e) as c:
        for i in range(n):
            vals = {**base, "number": i + 1, "t_start_ns": 10**18 + i * 10**11, "work_mode": "fuel"}
            s = PassSummary(**vals)  # type: ignore[arg-type]
            db.write_pass(c, rec, rec, PassResult(s, []), db.UpsertCounts())
    r = runner.invoke(app, ["passes", "list", "--db", str(tmp_path / "many.sqlite")])
    assert r.exit_code == 0, r.output
    lines = r.output.splitlines()
    assert lines[0].startswith(f"{n} pass(es)")
    body = lines[3:]
    assert len(body) == n and all(len(x) == len(lines[1]) for x in body)
    assert body[0].split()[:2] == ["1", "big"] and "fuel" in body[-1]


def test_the_pass_log_forgets_files_no_pass_can_start_in(tmp_path: Path) -> None:
    from logger.agronomy.feed import PassLog
    from processing.passes import PassParams

    plog = PassLog(db.open_db(str(tmp_path / "s.sqlite")), "t", PassParams(), {"session_id": "s"}, background=False)
    key = "tlog/t/derived/state"
    t = 0
    for i in range(300):  # a day split into 300 files of a second each, the implement raised throughout
        plog.file_opened(str(tmp_path / f"f{i}.mcap"), i)
        for _ in range(50):
            t += 20_000_000
            m = pb.DerivedState(seq=t, t_ns=t, iid_mm=-100.0, set_depth_mm=400.0, speed_m_s=1.0, work_mode="depth")
            plog.observe(key, m, b"", 10**18 + t, 0)
        plog.file_closed(10**18 + t - 10**9, 10**18 + t)
    # the tracker keeps at most 4096 rows (82 s) while no pass is open: the files those span and no more
    assert len(plog._spans) <= 4096 // 50 + 2
    plog.close()


def test_the_pass_log_reads_the_index_s_inputs_from_the_derived_state() -> None:
    # an AID fault active marks the depth wheel untrusted; a state from before the estimator carries no spread
    from logger.agronomy.feed import _derived_value

    m = pb.DerivedState(aid_mm=380.0, depth_mm=401.0)
    m.active_faults.extend(["AID_PLAUSIBILITY"])
    assert _derived_value(m, "aid_faulted") == 1.0 and _derived_value(m, "depth_std_mm") == 0.0
    ok = pb.DerivedState(aid_mm=380.0, depth_std_mm=7.5)
    ok.active_faults.extend(["LLP"])
    assert _derived_value(ok, "aid_faulted") == 0.0 and _derived_value(ok, "depth_std_mm") == 7.5
