"""The real tractor CAN captures: damaged rows reported, values decoded
exactly as by hand, `tlog can import` into MCAP."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
from typer.testing import CliRunner

from logger.cli import app
from logger.offline.can_capture import CaptureReport, read_capture
from schemas.codec import j1939_decoder

CAPTURES = [("jd5055e-hydraulics.csv", "keysight"), ("jd5055e-transmission2InGear.csv", "polycan")]


def _frames(shared_dir: Path, name: str, fmt: str):  # type: ignore[no-untyped-def]
    rep = CaptureReport()
    with open(shared_dir / "data" / "can" / name, newline="") as fh:
        frames = list(read_capture(fh, fmt, rep))
    return frames, rep


@pytest.mark.parametrize(("name", "fmt"), CAPTURES)
def test_capture_values_are_plausible_and_equal_to_decoding_by_hand(shared_dir: Path, name: str, fmt: str) -> None:
    frames, rep = _frames(shared_dir, name, fmt)
    assert rep.frames == len(frames) > 1000
    dec = j1939_decoder()
    rpm, fuel, gspeed = [], [], []
    for f in frames:
        d = dec.decode(f.t_ns, f.can_id, f.data, f.extended)
        pgn = (f.can_id >> 8) & 0x3FFFF
        b = f.data
        if pgn == 0xF004:  # EEC1: bytes 4-5, 0.125 rpm/bit
            raw = b[3] | b[4] << 8
            assert d is not None and d.value("EngSpeed") == (raw * 0.125 if raw < 0xFE00 else d.value("EngSpeed"))
            rpm.append(d.value("EngSpeed"))
        elif pgn == 0xFEF2:  # LFE: bytes 1-2, 0.05 L/h per bit
            raw = b[0] | b[1] << 8
            assert d is not None and d.value("EngFuelRate") == raw * 0.05
            fuel.append(d.value("EngFuelRate"))
        elif pgn == 0xFE49:  # GBSD: bytes 1-2, 0.001 m/s per bit; FFFF: not available
            raw = b[0] | b[1] << 8
            assert d is not None
            s = d.signals["GroundBasedMachineSpeed"]
            assert s.raw == raw
            assert (math.isnan(s.value) and s.flags == 32) if raw >= 0xFF00 else s.value == raw * 0.001
            gspeed.append(s)
    import statistics

    # idling and working, not racing (the in-gear capture starts with the engine being started)
    assert len(rpm) > 200 and min(rpm) >= 0 and max(rpm) <= 2500
    assert 700 <= statistics.median(r for r in rpm if r > 0) <= 2500
    assert fuel and min(fuel) >= 0 and max(fuel) < 40  # L/h of a 55 hp tractor
    # this tractor has no ground-speed radar: it sends FFFF, which is flagged, never used as 65.535 m/s
    assert gspeed and all(s.flags == 32 for s in gspeed)


def test_damaged_oscilloscope_rows_are_reported_with_line_numbers(shared_dir: Path) -> None:
    frames, rep = _frames(shared_dir, "jd5055e-hydraulics.csv", "keysight")
    lines = dict(rep.rejected)
    assert lines[28] == "no identifier"  # ",223.5ms,Serial1,,,,47 FF ..."
    assert "16 bytes, DLC says 8" in lines[58]  # two frames' bytes merged into one row
    assert rep.rows == len(frames) + len(rep.rejected) == 1930  # every row after the header, kept or reported
    assert {f.line for f in frames}.isdisjoint(lines)


def test_candump_formats_round_trip(tmp_path: Path) -> None:
    text = (
        "(1700000000.000100) can0 0CF00400#F07D82401CFFFFFF\n"
        "(1700000000.000200) can0 18FEF200#1C00FFFE00000000\n"
        " can0  18FEF200   [8]  1C 00 FF FE 00 00 00 00\n"
        "(1700000000.0003) can0 0CF00400#F07D8\n"
        "nonsense\n"
    )
    rep = CaptureReport()
    frames = list(read_capture(text.splitlines(), "candump", rep))
    assert [f.line for f in frames] == [1, 2, 3] and frames[0].t_ns == 1_700_000_000_000_100_000
    assert frames[1].data == frames[2].data == bytes.fromhex("1C00FFFE00000000")
    assert [n for n, _ in rep.rejected] == [4, 5]


def test_can_import_command(shared_dir: Path, tmp_path: Path) -> None:
    out = tmp_path / "can.mcap"
    cap = shared_dir / "data" / "can" / "jd5055e-hydraulics.csv"
    r = CliRunner().invoke(app, ["can", "import", str(cap), "--format", "keysight", "--out", str(out)])
    assert r.exit_code == 0, r.output
    assert f"{cap}:28: rejected: no identifier" in r.stderr
    assert "EEC1.EngSpeed rpm: 222 values" in r.stdout
    from storage.mcap_io import read_decoded

    by_topic: dict[str, list] = {}
    for t, _lt, m in read_decoded(out):
        by_topic.setdefault(t, []).append(m)
    assert len(by_topic["tlog/mf8480/can/frames"]) == 1795
    eec1 = by_topic["tlog/mf8480/can/EEC1"]
    assert len(eec1) == 222 and {s.name for s in eec1[0].signals} >= {"EngSpeed", "ActualEngPercentTorque"}
    r = CliRunner().invoke(app, ["can", "import", str(cap), "--format", "nosuch"])
    assert r.exit_code == 2
