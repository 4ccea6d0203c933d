"""The office node and `tlog sync` through the router on loopback, into a real PostgreSQL."""

from __future__ import annotations

import hashlib
import json
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
import zenoh
from sqlalchemy import text

from logger.fleet.office import OfficeNode
from logger.fleet.sync import SyncClient, dumps, local_passes
from storage import fleet_db
from storage import summary_db as sdb


def _sha(p: Path) -> str:
    return hashlib.sha256(p.read_bytes()).hexdigest()


@pytest.fixture()
def office(open_office: Callable[[], zenoh.Session], pg_url: str, tmp_path: Path):  # type: ignore[no-untyped-def]
    node = OfficeNode(open_office(), tmp_path / "office", pg_url, flush_s=0.2)
    yield node
    node.close()


def _client(open_tractor: Callable[..., zenoh.Session], t1_dir: Path, **kw: Any) -> SyncClient:
    s = open_tractor("t1")
    time.sleep(0.3)
    return SyncClient(s, "t1", t1_dir, t1_dir / "tlog.sqlite", settle_s=0.0, **kw)


def test_sync_puts_every_pass_and_file_once(
    office: OfficeNode, open_tractor: Callable[..., zenoh.Session], t1_dir: Path
) -> None:
    client = _client(open_tractor, t1_dir)
    rep = client.run()
    assert rep.complete, rep.errors
    assert rep.passes_inserted == 2 and rep.files_sent == 3 and rep.pending_files == 0 and rep.pending_passes == 0
    for f in sorted(t1_dir.glob("*.mcap")):  # byte-identical copies, each with its sidecar
        copy = office.out_dir / "t1" / "synced" / f.name
        assert _sha(copy) == _sha(f)
        side = json.loads(copy.with_name(f.name + ".sync.json").read_text())
        assert side["copy"] == "synced" and side["sha256"] == _sha(f) and side["tractor"] == "t1"
    assert office.engine is not None
    local = local_passes(sdb.open_db(t1_dir / "tlog.sqlite"))
    rows = sdb.list_passes(office.engine)
    assert [(r["session_id"], r["number"]) for r in rows] == [(p["session_id"], p["number"]) for p in local]
    assert {r["tractor"] for r in rows} == {"t1"}
    for r, p in zip(rows, local, strict=True):
        assert r["fx_kn_mean"] == p["summary"]["fx_kn_mean"] and r["file"] == p["start"]["name"]
    with office.engine.connect() as c:
        n_cells = c.execute(text("SELECT count(*), count(DISTINCT tractor), min(tractor) FROM cell")).one()
    assert n_cells[0] == sum(len(p["cells"]) for p in local) and n_cells[1:] == (1, "t1")
    # sending again changes nothing: one row per pass, nothing re-sent
    client.confirmed.clear()
    again = client.run()
    assert again.complete and again.passes_sent == 0 and again.files_sent == 0 and again.files_have == 3
    forced = client.ask("passes/put", dumps({"passes": [{"digest": "x", **local[0]}]}))
    assert forced["unchanged"] == 1 and forced["inserted"] == 0
    assert len(sdb.list_passes(office.engine)) == 2
    time.sleep(0.5)
    (t,) = fleet_db.tractors(office.engine)
    assert t["tractor"] == "t1" and t["pending_files"] == 0 and t["pending_passes"] == 0 and t["passes"] == 2
    assert t["newest_pass_end_ns"] == max(p["summary"]["t_end_ns"] for p in local)


def test_a_transfer_cut_mid_file_resumes_where_it_stopped(
    office: OfficeNode, open_tractor: Callable[..., zenoh.Session], t1_dir: Path
) -> None:
    client = _client(open_tractor, t1_dir, chunk_bytes=256 * 1024)
    f = client.local_files()[0]
    data = f.path.read_bytes()
    half = (len(data) // 2) // (256 * 1024) * (256 * 1024)
    assert client.ask("files/offer", dumps(f.offer()))["offset"] == 0
    for off in range(0, half, 256 * 1024):  # half the file, then the link "drops"
        chunk = data[off : off + 256 * 1024]
        att = dumps({"name": f.name, "offset": off, "size": f.size, "sha256": hashlib.sha256(chunk).hexdigest()})
        assert client._first(client._send("files/chunk", chunk, att), "chunk")["ok"]
    # a damaged chunk is refused and the office keeps what it had verified
    bad = dumps({"name": f.name, "offset": half, "size": f.size, "sha256": "0" * 64})
    r = client._first(client._send("files/chunk", data[half : half + 100], bad), "chunk")
    assert r == {"ok": False, "offset": half, "error": "chunk checksum mismatch"}
    assert client.ask("files/offer", dumps(f.offer()))["offset"] == half
    rep = client.run(passes=False)
    assert rep.complete and rep.files_resumed == 1 and rep.files_sent == 3
    others = sum(g.size for g in client.local_files()[1:])
    assert rep.bytes_sent == f.size - half + others
    assert _sha(office.out_dir / "t1" / "synced" / f.name) == _sha(f.path)


def test_bad_requests_get_a_clear_error_and_change_nothing(
    office: OfficeNode, open_tractor: Callable[..., zenoh.Session], t1_dir: Path
) -> None:
    from logger.fleet.config import FleetError

    client = _client(open_tractor, t1_dir)
    with pytest.raises(FleetError, match="bad files/offer"):
        client.ask("files/offer", dumps({"name": "../../etc/passwd.mcap", "size": 1, "sha256": ""}))
    with pytest.raises(FleetError, match="bad passes/put"):
        client.ask("passes/put", b"{not json")
    r = client.ask("passes/put", dumps({"passes": [{"digest": "d", "session_id": "s", "number": 1}]}))
    assert r["inserted"] == 0 and len(r["errors"]) == 1
    assert office.engine is not None and sdb.list_passes(office.engine) == []
    assert office.stats.sync_errors >= 2


def test_postgis_geometry_reads_back_with_a_spatial_query(
    office: OfficeNode, open_tractor: Callable[..., zenoh.Session], t1_dir: Path
) -> None:
    assert office.engine is not None
    if not fleet_db.has_geometry(office.engine):
        pytest.skip("PostGIS is not installed (Debian: postgresql-15-postgis-3, as .ci/run installs)")
    assert _client(open_tractor, t1_dir).run(files=False).complete
    with office.engine.connect() as c:
        srids = c.execute(text("SELECT Find_SRID('public', 'cell', 'geom'), Find_SRID('public', 'pass', 'geom')")).one()
        assert tuple(srids) == (4326, 4326)
        idx = c.execute(text("SELECT indexname FROM pg_indexes WHERE indexdef LIKE '%USING gist%' ORDER BY 1")).all()
        assert [i[0] for i in idx] == ["ix_cell_geom", "ix_field_geom", "ix_pass_geom"]
        p = c.execute(text("SELECT id, start_lat_deg, start_lon_deg, area_ha, distance_m FROM pass ORDER BY number"
                           " LIMIT 1")).one()
        width_m = p.area_ha * 1e4 / p.distance_m
        areas = c.execute(text("SELECT ST_Area(geom::geography) / length_m FROM cell WHERE pass_id = :p AND"
                               " geom IS NOT NULL AND length_m > 1"), {"p": p.id}).scalars().all()
        assert areas and all(abs(a - width_m) < 0.05 * width_m for a in areas)  # strips the implement's width
        # the cells within 0.5 m of where the first pass started: its first cell, of no other pass
        near = c.execute(
            text("SELECT pass_id, cell_index, tractor FROM cell WHERE ST_DWithin(geom::geography,"
                 " ST_SetSRID(ST_MakePoint(:lon, :lat), 4326)::geography, 0.5)"),
            {"lon": p.start_lon_deg, "lat": p.start_lat_deg},
        ).all()
        assert [tuple(r) for r in near] == [(p.id, 0, "t1")]
        inside = c.execute(text("SELECT bool_and(ST_Intersects(c.geom, ST_Buffer(p.geom::geography, 10)::geometry))"
                                " FROM cell c JOIN pass p ON p.id = c.pass_id WHERE c.geom IS NOT NULL")).scalar()
        assert inside is True


def test_fleet_status_shows_what_waits_and_the_newest_pass(
    office: OfficeNode, open_tractor: Callable[..., zenoh.Session], open_office: Callable[[], zenoh.Session],
    t1_dir: Path,
) -> None:
    from logger.fleet.agent import FleetAgent
    from logger.fleet.status import fleet_status, status_rows

    s = open_tractor("t1")
    agent = FleetAgent(s, "t1", t1_dir, t1_dir / "tlog.sqlite", sync_every_s=None, settle_s=0.0)
    try:
        assert office.engine is not None
        asker = open_office()
        time.sleep(0.5)
        before = fleet_status(office.engine, asker)
        assert [b.tractor for b in before] == ["t1"] and before[0].link == "up" and before[0].passes == 0
        assert before[0].answer is not None and before[0].answer["recording"] == ""
        first = agent.client.run(files=False)  # passes first: the files still wait
        assert first.complete and first.pending_files == 3
        time.sleep(0.5)
        (mid,) = fleet_status(office.engine)  # from the database alone
        assert (mid.pending_files, mid.pending_passes, mid.passes) == (3, 0, 2)
        assert mid.pending_bytes == sum(f.stat().st_size for f in t1_dir.glob("*.mcap"))
        assert agent.client.run().complete
        time.sleep(0.5)
        (after,) = fleet_status(office.engine, asker)
        assert (after.pending_files, after.pending_passes, after.files) == (0, 0, 3)
        newest = max(p["summary"]["t_end_ns"] for p in local_passes(sdb.open_db(t1_dir / "tlog.sqlite")))
        assert after.newest_pass_end_ns == newest
        row = status_rows([after], newest)[0]
        assert row[:2] == ["t1", "up"] and row[3:7] == ["0", "0.0", "0", "2"] and row[8] == "3"
    finally:
        agent.close()
