"""A synthetic season with known values for the web app's tests: two fields,
two seasons of the same four lines on one of them (season two's soil
resistance exactly 3 kN above season one's), a field whose recording file is
absent, and a pass without GNSS and without a field. Each recording that
exists is a small MCAP file with tlog's metadata (who drove the hitch) and the
controller's derived state at 50 Hz over its passes (draught a known ramp)."""

from __future__ import annotations

import math
from dataclasses import fields as dc_fields
from datetime import UTC, datetime
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

import schemas
from processing.geo import to_wgs84
from processing.passes import Cell, PassResult, PassSummary
from schemas import messages_pb2 as pb
from storage import summary_db as sdb
from storage.mcap_io import McapWriter

LAT0, LON0 = 52.0, -0.6
WIDTH_M = 3.3
LENGTH_M = 100.0
CELL_M = 5.0
PASS_S = 60.0
RATE_HZ = 50
TRACTOR = "mf8480"


def t_ns(y: int, mo: int, d: int, h: int, mi: int = 0, s: float = 0.0) -> int:
    return int(datetime(y, mo, d, h, mi, tzinfo=UTC).timestamp() * 1e9 + s * 1e9)


def soil(east_m: float, season: int) -> float:
    """The synthetic soil resistance: a ramp along the field, 3 kN more in the second season."""
    return 30.0 + east_m / 10.0 + (3.0 if season == 2 else 0.0)


def fx_at(k: int) -> float:
    """The draught of the k-th derived sample of a recording: a known ramp."""
    return 20.0 + 0.01 * k


def summary(**kw: Any) -> PassSummary:
    vals: dict[str, Any] = {}
    for f in dc_fields(PassSummary):
        vals[f.name] = 0 if f.type in ("int", int) else "" if f.type in ("str", str) else math.nan
    vals.update(kw)
    return PassSummary(**vals)


def _cells(line: int, season: int, t0: int, placed: bool) -> list[Cell]:
    out = []
    n = int(LENGTH_M / CELL_M)
    north = line * WIDTH_M
    for i in range(n):
        e0, e1 = i * CELL_M, (i + 1) * CELL_M
        lat0, lon0 = to_wgs84(np.array(e0), np.array(north), LAT0, LON0)
        lat1, lon1 = to_wgs84(np.array(e1), np.array(north), LAT0, LON0)
        mid = (e0 + e1) / 2
        ts = t0 + int(i * PASS_S / n * 1e9)
        out.append(Cell(
            index=i, t_start_ns=ts, t_end_ns=ts + int(PASS_S / n * 1e9), along_m=e0, length_m=CELL_M,
            lat0_deg=float(lat0) if placed else math.nan, lon0_deg=float(lon0) if placed else math.nan,
            lat1_deg=float(lat1) if placed else math.nan, lon1_deg=float(lon1) if placed else math.nan,
            alt_m=100.0 + mid / 100.0, draught_kn=25.0 + line, depth_mm=300.0 + i, depth_error_mm=float(i - 10),
            specific_draught_kn_m=(25.0 + line) / WIDTH_M, soil_resistance_kn=soil(mid, season), slip_front=0.05,
            slip_rear=0.08 + 0.001 * i, fuel_l_ha=15.0, pitch_deg=0.1, sinkage_mm=20.0, roughness_mm=math.nan,
            samples=30 + i,
        ))  # fmt: skip
    return out


def _write_mcap(path: Path, hitch: str, spans: list[tuple[int, int, str, float]]) -> None:
    """A recording: metadata and derived state at 50 Hz over each (t0, t1, mode, set depth)."""
    with McapWriter(path, fsync=False, schema_for=schemas.schema_for) as w:
        w.metadata("tlog.recording", {"tractor_id": TRACTOR, "sim_hitch": hitch, "session_id": path.stem})
        topic = f"tlog/{TRACTOR}/derived/state"
        k = 0
        for t0, t1, mode, set_mm in spans:
            n = int((t1 - t0) / 1e9 * RATE_HZ)
            for j in range(n + 1):
                t = t0 + j * 1_000_000_000 // RATE_HZ
                m = pb.DerivedState(tractor=TRACTOR, seq=k, t_ns=t, fx_kn=fx_at(k), depth_mm=set_mm + 5.0,
                                    aid_mm=set_mm, iid_mm=set_mm - 5.0, speed_m_s=LENGTH_M / PASS_S,
                                    slip_rear=0.1, fuel_l_h=20.0, work_mode=mode, set_depth_mm=set_mm)  # fmt: skip
                w.write(topic, "tlog.v1.DerivedState", schemas.encode(m), t, t, k)
                k += 1


#: (field, season, session, hitch, file present, passes: (line, mode, set depth, fx mean, placed))
PLAN: list[tuple[str, int, str, str, bool, list[tuple[int, str, float, float, bool]]]] = [
    ("north-7", 1, "s2025", "draught", True,
     [(0, "depth", 300.0, 21.0, True), (1, "depth", 300.0, 24.0, True), (2, "depth", 300.0, 22.5, True),
      (3, "depth", 300.0, 27.0, True)]),
    ("north-7", 2, "s2026", "tlog", True,
     [(0, "fuel", 400.0, 30.0, True), (1, "fuel", 400.0, 23.0, True), (2, "fuel", 400.0, 26.0, True),
      (3, "fuel", 400.0, 28.5, True)]),
    ("home", 2, "shome", "mixed", False, [(0, "work-rate", 350.0, 19.0, True), (1, "work-rate", 350.0, 20.5, True)]),
    ("", 2, "snofield", "position", False, [(0, "depth", 250.0, 18.0, False)]),
]  # fmt: skip
START = {1: (2025, 6, 1), 2: (2026, 6, 2)}


def build_season(folder: Path, db: str) -> SimpleNamespace:
    folder.mkdir(parents=True, exist_ok=True)
    engine = sdb.open_db(db)
    counts = sdb.UpsertCounts()
    ids: dict[tuple[str, int, int], int] = {}
    info: dict[int, dict[str, Any]] = {}
    hour = {"s2025": 8, "s2026": 8, "shome": 11, "snofield": 14}
    for field, season, session, hitch, present, passes in PLAN:
        y, mo, d = START[season]
        path = folder / f"tlog_{session}.mcap"
        spans = []
        rec = sdb.RecordingInfo(path=str(path), session_id=session, file_index=0, tractor=TRACTOR, field=field,
                                source="synthetic", start_ns=t_ns(y, mo, d, hour[session]),
                                end_ns=t_ns(y, mo, d, hour[session], 30))  # fmt: skip
        with sdb.transaction(engine) as conn:
            for n, (line, mode, set_mm, fx, placed) in enumerate(passes, start=1):
                t0 = t_ns(y, mo, d, hour[session], s=60.0 + 120.0 * n)
                t1 = t0 + int(PASS_S * 1e9)
                spans.append((t0, t1, mode, set_mm))
                s = summary(
                    number=n, t_start_ns=t0, t_end_ns=t1, duration_s=PASS_S, distance_m=LENGTH_M,
                    area_ha=LENGTH_M * WIDTH_M / 10_000, speed_mean_m_s=LENGTH_M / PASS_S,
                    start_lat_deg=LAT0 if placed else math.nan, start_lon_deg=LON0 if placed else math.nan,
                    end_lat_deg=LAT0 if placed else math.nan, end_lon_deg=LON0 + 0.0015 if placed else math.nan,
                    gnss_fixes=600 if placed else 0, fx_kn_mean=fx, depth_mm_mean=set_mm - 10.0 + line,
                    aid_mm_mean=set_mm - 8.0, work_mode=mode, set_depth_mm=set_mm, in_band_share=0.5 + 0.1 * line,
                    soil_resistance_kn=soil(50.0, season), fuel_l_ha=14.0 + line, slip_rear_mean=0.1,
                    ended_by="raised", cell_m=CELL_M, samples=int(PASS_S * RATE_HZ),
                )  # fmt: skip
                pid = sdb.write_pass(conn, rec, rec, PassResult(s, _cells(line, season, t0, placed)), counts)
                ids[(field, season, n)] = pid
                info[pid] = {"field": field, "season": season, "mode": mode, "set": set_mm, "fx": fx, "hitch": hitch,
                             "t0": t0, "t1": t1, "present": present, "placed": placed, "line": line}  # fmt: skip
        if present:
            _write_mcap(path, hitch, spans)
    engine.dispose()
    return SimpleNamespace(
        folder=folder,
        db=db,
        ids=ids,
        info=info,
        soil=soil,
        fx_at=fx_at,
        lat0=LAT0,
        lon0=LON0,
        width_m=WIDTH_M,
        length_m=LENGTH_M,
        rate_hz=RATE_HZ,
    )


@pytest.fixture(scope="session")
def season(tmp_path_factory: pytest.TempPathFactory) -> SimpleNamespace:
    """The synthetic season (SQLite): folder, database path, pass ids by (field, season, number), what each is."""
    root = tmp_path_factory.mktemp("web-season")
    return build_season(root / "recordings", str(root / "tlog.sqlite"))


@pytest.fixture(scope="session")
def client(season: SimpleNamespace) -> Any:
    from starlette.testclient import TestClient

    from logger.agronomy.web.app import ServeOptions, create_app

    app = create_app(ServeOptions(db=season.db, recordings=season.folder))
    with TestClient(app) as c:
        yield c


def chromium_path() -> str | None:
    import shutil

    for p in ("/usr/bin/chromium", "/usr/bin/chromium-browser"):
        if Path(p).exists():
            return p
    return shutil.which("chromium")
