"""The NMEA serial source through a real pseudo-terminal pair, against gpsd's
decoding of the same logs; and `tlog gnss import`."""

from __future__ import annotations

import json
import math
import os
import threading
import time
import tty
from pathlib import Path

import pytest
from typer.testing import CliRunner

from logger.cli import app
from logger.runtime.sources import SourceError, open_source
from processing.nmea import STATUS_OF_QUALITY

LOGS = ["nmea-rtk.log", "ublox-f9p-hpnmea.log", "skytraq-PX1172RH_DS.log", "hemi.log", "nmea-fuzzy-cases.log"]
POSITION = ("GGA", "RMC", "GNS", "GLL")


def _pty() -> tuple[int, str]:
    master, slave = os.openpty()
    tty.setraw(slave)  # bytes as sent: no echo, no CR/LF translation
    name = os.ttyname(slave)
    return master, name


def _feed(master: int, data: bytes) -> threading.Thread:
    def run() -> None:
        for i in range(0, len(data), 200):
            os.write(master, data[i : i + 200])
            time.sleep(0.001)

    t = threading.Thread(target=run, daemon=True)
    t.start()
    return t


@pytest.mark.parametrize("log", LOGS)
def test_serial_source_decodes_what_gpsd_decodes(preset, shared_dir: Path, log: str) -> None:  # type: ignore[no-untyped-def]
    path = shared_dir / "data" / "nmea" / log
    master, port = _pty()
    src = open_source("nmea", preset, port=port, baud=115200)
    try:
        data = path.read_bytes() + b"\n"
        n_lines = data.count(b"\n")
        feeder = _feed(master, data)
        blocks = []
        deadline = time.monotonic() + 30
        while src.lines < n_lines and time.monotonic() < deadline:  # type: ignore[attr-defined]
            blocks.extend(src.read(0.2))
        feeder.join(5)
    finally:
        src.close()
        os.close(master)
    assert src.lines == n_lines  # type: ignore[attr-defined]
    # pair each position sentence with the block made from it; compare gpsd's report after it
    compared = 0
    it = iter(blocks)
    block = None
    for ln in (shared_dir / "data" / "nmea" / f"{log}.chk").read_text().splitlines():
        if ln.startswith("{"):
            r = json.loads(ln)
            if r.get("class") != "TPV" or "lat" not in r or block is None:
                continue
            g = block.gnss
            assert abs(g.lat_deg - r["lat"]) <= 1e-8 and abs(g.lon_deg - r["lon"]) <= 1e-8, g.nmea
            if "altMSL" in r:
                assert abs(g.alt_m - r["altMSL"]) <= 1e-3, g.nmea
            assert (3 if math.isfinite(g.alt_m) else 2) == r["mode"], g.nmea
            assert STATUS_OF_QUALITY[g.fix_quality] == r.get("status", 1), g.nmea
            compared += 1
        elif not ln.startswith("#") and ln[3:6] in POSITION and ln[1:3] in ("GP", "GN", "GL", "GA", "GB"):
            block = next(it)
            assert block.gnss.nmea == [ln.strip()]
    assert compared >= 15


def test_missing_device_is_a_clear_error(preset) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(SourceError, match="/dev/ttyNOSUCH"):
        open_source("nmea", preset, port="/dev/ttyNOSUCH")
    with pytest.raises(SourceError, match="needs a serial port"):
        open_source("nmea", preset)


def test_gnss_import_jsonl_and_mcap(shared_dir: Path, tmp_path: Path) -> None:
    src = (shared_dir / "data" / "nmea" / "nmea-rtk.log").read_text().splitlines()
    damaged = [*src[:20], "$GNGGA,bad*00", src[20][:30], *src[20:]]
    f = tmp_path / "cap.log"
    f.write_text("\n".join(damaged) + "\n")
    r = CliRunner().invoke(app, ["gnss", "import", str(f)])
    assert r.exit_code == 0, r.output
    lines = [json.loads(x) for x in r.stdout.splitlines() if x.startswith("{")]
    assert lines[0]["lat_deg"] == pytest.approx(41.574965910, abs=1e-8)
    assert {"time_utc", "lat_deg", "lon_deg", "alt_m", "fix_quality", "satellites", "hdop"} <= set(lines[-1])
    assert {x["fix_quality"] for x in lines} >= {2, 4}
    assert f"{f}:21: rejected: checksum" in r.stderr and f"{f}:22: rejected:" in r.stderr
    out = tmp_path / "gnss.mcap"
    r = CliRunner().invoke(app, ["gnss", "import", str(f), "--out", str(out)])
    assert r.exit_code == 0, r.output
    from storage.mcap_io import read_decoded

    fixes = [m for _t, _lt, m in read_decoded(out)]
    assert len(fixes) == len(lines) and fixes[0].lat_deg == pytest.approx(lines[0]["lat_deg"], abs=1e-9)
