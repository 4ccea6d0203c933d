"""NMEA parsing against gpsd's own decoding of real receiver logs, and fuzzed input."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from processing.nmea import NmeaDecoder, sentence

LOGS = ["nmea-rtk.log", "ublox-f9p-hpnmea.log", "skytraq-PX1172RH_DS.log", "hemi.log", "nmea-fuzzy-cases.log"]


def gpsd_reports(chk: Path) -> list[tuple[str, list[dict]]]:
    """(input line, gpsd's JSON reports after it) from a .log.chk file."""
    out: list[tuple[str, list[dict]]] = []
    for ln in chk.read_text().splitlines():
        if ln.startswith("{"):
            if out:
                out[-1][1].append(json.loads(ln))
        else:
            out.append((ln, []))
    return out


def compare_with_gpsd(fixes_after_line: list, reports: list[tuple[str, list[dict]]]) -> int:
    """Every gpsd fix report (TPV with a position) against the state decoded
    after the same line: lat/lon within 1e-8 deg, altitude within 1 mm, mode,
    status and time the same. Returns how many reports were compared."""
    n = 0
    for (line, reps), fix in zip(reports, fixes_after_line, strict=True):
        for r in reps:
            if r.get("class") != "TPV" or "lat" not in r:
                continue
            n += 1
            assert fix is not None, line
            assert abs(fix.lat_deg - r["lat"]) <= 1e-8 and abs(fix.lon_deg - r["lon"]) <= 1e-8, line
            if "altMSL" in r:
                assert abs(fix.alt_m - r["altMSL"]) <= 1e-3, line
            assert fix.mode == r["mode"], line
            assert fix.status == r.get("status", 1), line
            if "time" in r:
                from logger.offline.gnss_import import _iso

                assert _iso(fix.time_utc_ns) == r["time"], line
    return n


@pytest.mark.parametrize("log", LOGS)
def test_decoder_agrees_with_gpsd(shared_dir: Path, log: str) -> None:
    reports = gpsd_reports(shared_dir / "data" / "nmea" / f"{log}.chk")
    dec = NmeaDecoder()
    states = []
    for i, (line, _r) in enumerate(reports, 1):
        dec.feed(line, i)
        states.append(dec.state)
    n = compare_with_gpsd(states, reports)
    assert n >= 15
    assert dec.counts.get("checksum", 0) == 0 and dec.counts.get("malformed", 0) == 0


def test_rtk_fixed_and_float_are_told_apart(shared_dir: Path) -> None:
    d = NmeaDecoder()
    qualities = set()
    for name in ("nmea-rtk.log", "skytraq-PX1172RH_DS.log"):
        for ln in (shared_dir / "data" / "nmea" / name).read_text().splitlines():
            f = d.feed(ln)
            if f is not None and f.has_position:
                qualities.add(f.fix_quality)
    assert {2, 4, 5} <= qualities  # DGPS, RTK fixed, RTK float


def test_bad_lines_are_counted_with_their_line_numbers() -> None:
    good = sentence("GPGGA,132819.60,4134.49795459,N,09345.03431408,W,4,10,0.9,278.161,M,-31.442,M,6.6,0133")
    lines = [good, good[:-2] + "00", "$GPGGA,1,2*7F", "garbage", sentence("XXGGA" + good[6:-3]), "", "# note"]
    d = NmeaDecoder()
    for i, ln in enumerate(lines, 1):
        d.feed(ln, i)
    assert d.counts == {"accepted": 1, "checksum": 2, "malformed": 1, "unsupported": 1}
    assert [n for n, _ in d.rejected] == [2, 3, 4]
    assert "checksum" in d.rejected[0][1]
    assert d.state.lat_deg == pytest.approx(41.574965910, abs=1e-8) and d.state.fix_quality == 4


@settings(max_examples=300, deadline=None)
@given(
    st.lists(st.one_of(st.text(max_size=90), st.binary(max_size=90).map(lambda b: b.decode("latin-1"))), max_size=20),
    st.integers(0, 80),
)
def test_fuzzed_and_truncated_lines_never_raise(junk: list[str], cut: int) -> None:
    good = sentence("GNRMC,132819.60,A,4134.49795459,N,09345.03431408,W,0.148,124.888,180320,11.5985,E,D")
    lines = [*junk, good[:cut], good, sentence("GNGGA," + ",".join(junk[:3]))]
    d = NmeaDecoder()
    for i, ln in enumerate(lines, 1):
        d.feed(ln, i)
    counted = sum(d.counts.values())
    nonblank = sum(1 for ln in lines if ln.strip() and not ln.lstrip().startswith("#"))
    assert counted == nonblank  # every line accepted or counted as rejected
    assert d.counts["accepted"] >= 1  # the good line got through the junk
