"""Captures from the real world never give a traceback: `tlog can import` and
`tlog gnss import` of files with negative times, times going backwards or
repeating, missing and extra columns, CRLF and a byte-order mark, damaged
rows, empty files and plain garbage, through the command line; and a large
capture streamed in bounded memory."""

from __future__ import annotations

import itertools
import re
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from mcap.reader import make_reader
from typer.testing import CliRunner

from logger.cli import app
from logger.offline.timeline import parse_utc
from processing.nmea import sentence

runner = CliRunner()
SETTINGS = settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])


def _run(args: list[str]) -> Any:
    r = runner.invoke(app, args)
    # never a traceback: a clean exit (0), or one usage line (2)
    assert r.exception is None or isinstance(r.exception, SystemExit), r.output
    assert "Traceback" not in r.output
    return r


def _messages(path: Path, topic_end: str) -> list[tuple[int, int]]:
    with open(path, "rb") as fh:
        return [
            (m.log_time, m.publish_time)
            for _s, ch, m in make_reader(fh).iter_messages(log_time_order=False)
            if ch.topic.endswith(topic_end)
        ]


# --- CAN --------------------------------------------------------------------------------------

frames_st = st.lists(
    st.tuples(
        st.integers(-5_000_000, 5_000_000),  # µs: negative before a trigger
        st.sampled_from([0x0CF00400, 0x18FEF200, 0x18FEF100, 0x0CFE4900, 0x123]),
        st.binary(min_size=0, max_size=8),
    ),
    min_size=0,
    max_size=25,
)
layout_st = st.fixed_dictionaries(
    {
        "order": st.sampled_from(["sorted", "as-drawn", "duplicates"]),
        "bom": st.booleans(),
        "crlf": st.booleans(),
        "extra_column": st.booleans(),
        "short_rows": st.sets(st.integers(0, 24), max_size=3),
        "garbage_rows": st.lists(st.text(max_size=30), max_size=3),
        "start": st.booleans(),
    }
)


def _order(frames: list[tuple[int, int, bytes]], how: str) -> list[tuple[int, int, bytes]]:
    if how == "sorted":
        return sorted(frames)
    if how == "duplicates":
        return [f for f in frames for _ in (0, 1)]
    return frames


def _render(fmt: str, frames: list[tuple[int, int, bytes]], lay: dict[str, Any]) -> tuple[str, int]:
    """The capture's text, and how many of its rows are good frames."""
    rows: list[str] = []
    good = 0
    for i, (t_us, ident, data) in enumerate(frames):
        hexs = " ".join(f"{b:02X}" for b in data)
        if fmt == "candump":
            sign = "-" if t_us < 0 else ""
            row = f"({sign}{abs(t_us) // 1_000_000}.{abs(t_us) % 1_000_000:06d}) can0 {ident:08X}#{data.hex().upper()}"
        elif fmt == "keysight":
            cells = ["", f"{t_us / 1000:.3f}ms", "Serial1", f"{ident:08X}", "Data", str(len(data)), hexs, "0000", ""]
            if lay["extra_column"]:
                cells.insert(2, "note")
            row = ",".join(cells)
        else:
            pgn = (ident >> 8) & 0x3FFFF
            if (pgn >> 8) & 0xFF < 240:
                pgn &= 0x3FF00  # PDU1: the destination is not part of the PGN
            cells = [str(i), f"{t_us / 1000:.3f}", str(pgn), str((ident >> 26) & 7), str(ident & 0xFF), "255", hexs,
                     "desc"]  # fmt: skip
            if lay["extra_column"]:
                cells.append("more")
            row = ",".join(cells)
        if i in lay["short_rows"] and fmt != "candump":
            row = ",".join(row.split(",")[:3])  # a row short of columns: damaged, reported
        else:
            good += 1
        rows.append(row)
    for g in lay["garbage_rows"]:
        rows.insert(len(rows) // 2, "#" + re.sub(r"[\r\n,]", " ", g))  # no commas: never a frame by chance
    header = {
        "keysight": "Marked,Time,Serial Bus,ID,Type,DLC,Data,CRC,Errors",
        "polycan": ",time,pgn,priority,source,destination,data,description",
        "candump": "",
    }[fmt]
    if fmt == "keysight" and lay["extra_column"]:
        header = "Marked,Time,Note,Serial Bus,ID,Type,DLC,Data,CRC,Errors"
    if fmt == "polycan" and lay["extra_column"]:
        header += ",extra"
    lines = ([header] if header else []) + rows
    nl = "\r\n" if lay["crlf"] else "\n"
    text = nl.join(lines) + (nl if lines else "")
    return ("\ufeff" + text if lay["bom"] and text else text), good


@SETTINGS
@given(fmt=st.sampled_from(["keysight", "polycan", "candump"]), frames=frames_st, lay=layout_st)
def test_can_import_takes_what_the_field_gives_and_says_what_it_did(
    tmp_path: Path, fmt: str, frames: list[tuple[int, int, bytes]], lay: dict[str, Any]
) -> None:
    frames = [(t, i, d if i != 0x123 else d[:8]) for t, i, d in _order(frames, lay["order"])]
    text, good = _render(fmt, frames, lay)
    cap = tmp_path / f"cap.{fmt}"
    cap.write_bytes(text.encode("utf-8"))
    out = tmp_path / f"out-{fmt}.mcap"
    out.unlink(missing_ok=True)
    start = "2026-06-01T06:00:00Z"
    r = _run(["can", "import", str(cap), "--format", fmt, "--out", str(out), *(["--start", start] if lay["start"]
                                                                              else [])])  # fmt: skip
    assert r.exit_code == 0, r.output
    if not text.strip() or (fmt != "candump" and not frames):
        assert not out.exists()
        return
    assert re.search(rf"\b{good} frames", r.stdout), r.stdout
    if not good:
        assert not out.exists()
        return
    msgs = _messages(out, "/can/frames")
    assert len(msgs) == good
    assert all(lt == pt >= 0 for lt, pt in msgs)
    kept = [f for i, f in enumerate(frames) if not (i in lay["short_rows"] and fmt != "candump")]
    t_first = kept[0][0] * 1000
    if lay["start"]:
        assert msgs[0][0] == parse_utc(start) and "anchored" in r.stdout
    elif t_first < 0:
        assert msgs[0][0] == 0 and "shifted by" in r.stdout
    # every frame keeps its distance from the first (or is placed at 0, before a negative first one)
    for (lt, _pt), (t_us, _i, _d) in zip(msgs, kept, strict=True):
        expect = lt - msgs[0][0]
        assert expect == t_us * 1000 - t_first or (lt == 0 and t_us * 1000 < t_first)
    ts = [f[0] for f in kept]
    if any(b < a for a, b in itertools.pairwise(ts)):
        assert "earlier than the one before them" in r.stdout
    if any(b == a for a, b in itertools.pairwise(ts)):
        assert "at the same time as the one before them" in r.stdout
    for n in lay["short_rows"]:
        if fmt != "candump" and n < len(frames):
            assert re.search(rf"{re.escape(str(cap))}:\d+: rejected: 3 columns", r.stderr)


@SETTINGS
@given(fmt=st.sampled_from(["keysight", "polycan", "candump"]), junk=st.binary(max_size=300))
def test_can_import_of_garbage_is_one_line_naming_the_file_and_row(tmp_path: Path, fmt: str, junk: bytes) -> None:
    cap = tmp_path / "junk.csv"
    cap.write_bytes(junk)
    r = _run(["can", "import", str(cap), "--format", fmt])
    assert r.exit_code in (0, 2), r.output
    if r.exit_code == 2:
        assert re.fullmatch(rf"{re.escape(str(cap))}:\d+: .+\n", r.stderr), r.stderr


def test_a_header_without_a_needed_column_is_one_line_and_exit_2(tmp_path: Path) -> None:
    cap = tmp_path / "scope.csv"
    cap.write_text("Marked,Time,Serial Bus,Type,DLC,Data\n,1.0ms,Serial1,Data,8,00 11 22 33 44 55 66 77\n")
    r = _run(["can", "import", str(cap), "--format", "keysight"])
    assert r.exit_code == 2
    assert r.stderr.strip() == (
        f"{cap}:1: not a Keysight serial-bus export: no 'id' column (header: marked, time, serial bus, type, dlc, data)"
    )


def test_oscilloscope_export_relative_to_its_trigger(tmp_path: Path) -> None:
    # the samples before the trigger at negative times: this once stopped with "argument out of range"
    rows = [f",{t:.1f}ms,Serial1,0CF00400,Data,8,F0 7D 82 40 1C FF FF FF,0000," for t in (-3.5, -1.0, 0.0, 2.5)]
    cap = tmp_path / "trigger.csv"
    cap.write_text("Marked,Time,Serial Bus,ID,Type,DLC,Data,CRC,Errors\n" + "\n".join(rows) + "\n")
    out = tmp_path / "trigger.mcap"
    r = _run(["can", "import", str(cap), "--format", "keysight", "--out", str(out)])
    assert r.exit_code == 0, r.output
    assert [lt for lt, _p in _messages(out, "/can/frames")] == [0, 2_500_000, 3_500_000, 6_000_000]
    assert "2 frames had negative times (before the trigger): every time shifted by +0.003500 s" in r.stdout


# --- GNSS -------------------------------------------------------------------------------------


def _rmc(t_s: int) -> str:
    hh, mm, ss = t_s // 3600 % 24, t_s // 60 % 60, t_s % 60
    return sentence(f"GNRMC,{hh:02d}{mm:02d}{ss:02d}.00,A,5204.4400,N,00037.6200,W,3.0,90.0,010626,,,A")


@SETTINGS
@given(
    times=st.lists(st.integers(0, 86_399), max_size=15),
    bom=st.booleans(),
    crlf=st.booleans(),
    junk=st.lists(st.text(max_size=40), max_size=3),
    overlong=st.booleans(),
)
def test_gnss_import_takes_what_the_field_gives(
    tmp_path: Path, times: list[int], bom: bool, crlf: bool, junk: list[str], overlong: bool
) -> None:
    lines = [_rmc(t) for t in times] + [j.replace("\n", " ").replace("\r", " ") for j in junk]
    if overlong:
        lines.insert(len(lines) // 2, "$" + "X" * 5000)
    nl = "\r\n" if crlf else "\n"
    data = (nl.join(lines) + (nl if lines else "")).encode()
    cap = tmp_path / "gnss.nmea"
    cap.write_bytes((b"\xef\xbb\xbf" if bom and data else b"") + data)
    out = tmp_path / "gnss.mcap"
    out.unlink(missing_ok=True)
    r = _run(["gnss", "import", str(cap), "--out", str(out)])
    assert r.exit_code == 0, r.output
    if not times:
        assert not out.exists()
        return
    msgs = _messages(out, "/gnss/data")
    assert len(msgs) == len(times) and all(lt == pt >= 0 for lt, pt in msgs)
    assert re.search(rf"\b{len(times)} fixes", r.stderr), r.stderr
    if any(b < a for a, b in itertools.pairwise(times)):
        assert "earlier than the one before them" in r.stderr
    if overlong:
        assert "rejected: line longer than 4096 bytes" in r.stderr
    r2 = _run(["gnss", "import", str(cap)])  # JSON lines on stdout, one per fix
    assert sum(1 for x in r2.stdout.splitlines() if x.startswith("{")) == len(times)


@SETTINGS
@given(junk=st.binary(max_size=400))
def test_gnss_import_of_garbage_never_gives_a_traceback(tmp_path: Path, junk: bytes) -> None:
    cap = tmp_path / "junk.nmea"
    cap.write_bytes(junk)
    r = _run(["gnss", "import", str(cap), "--out", str(tmp_path / "j.mcap")])
    assert r.exit_code in (0, 2), r.output


def test_empty_files_say_so(tmp_path: Path) -> None:
    empty = tmp_path / "empty.csv"
    empty.write_bytes(b"")
    for fmt in ("keysight", "polycan", "candump"):
        r = _run(["can", "import", str(empty), "--format", fmt, "--out", str(tmp_path / "e.mcap")])
        assert r.exit_code == 0 and "empty: no rows, nothing imported" in r.stdout
    r = _run(["gnss", "import", str(empty)])
    assert r.exit_code == 0 and "empty: no lines" in r.stderr
    assert not (tmp_path / "e.mcap").exists()


# --- bounded memory ----------------------------------------------------------------------------


_PEAK = (
    "import resource, sys\n"
    "from logger.cli import app\n"
    "try:\n"
    "    app(sys.argv[1:], standalone_mode=False)\n"
    "finally:\n"
    "    print('peak_kib', resource.getrusage(resource.RUSAGE_SELF).ru_maxrss, file=sys.stderr)\n"
)


def _peak_kib(args: list[str]) -> int:
    r = subprocess.run([sys.executable, "-P", "-c", _PEAK, *args], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    return int(re.findall(r"peak_kib (\d+)", r.stderr)[-1])


def test_a_large_capture_is_imported_in_bounded_memory(tmp_path: Path) -> None:
    """About 57 MB of a J1939 logger's export (long description cells, three
    rows in four damaged) and of NMEA with long junk lines: the importers' peak
    memory over a tiny file's stays far below the file's size."""
    small = tmp_path / "small.csv"
    head = ",time,pgn,priority,source,destination,data,description\n"
    small.write_text(head + "0,0.0,61444,3,0,255,F0 7D 82 40 1C FF FF FF,x\n")
    big = tmp_path / "big.csv"
    desc = "d" * 1100
    t0 = time.perf_counter()
    with open(big, "w") as fh:
        fh.write(head)
        block = []
        for i in range(50_000):
            if i % 4 == 0:
                block.append(f"{i},{i * 10}.0,61444,3,0,255,F0 7D 82 40 1C FF FF FF,{desc}\n")
            else:
                block.append(f"{i},{i * 10}.0,,3,0,255,F0 7D 82 40 1C FF FF FF,{desc}\n")  # no PGN: rejected
            if len(block) == 2500:
                fh.write("".join(block))
                block = []
    assert big.stat().st_size > 55e6, time.perf_counter() - t0
    base = _peak_kib(["can", "import", str(small), "--format", "polycan", "--out", str(tmp_path / "s.mcap")])
    peak = _peak_kib(["can", "import", str(big), "--format", "polycan", "--out", str(tmp_path / "b.mcap")])
    assert peak - base < 30 * 1024, (base, peak)
    nmea = tmp_path / "big.nmea"
    with open(nmea, "wb") as fh:
        junk = b"J" * 20_000 + b"\n"
        for t in range(3000):
            fh.write(_rmc(t).encode() + b"\r\n" + junk)
    assert nmea.stat().st_size > 55e6
    small_nmea = tmp_path / "small.nmea"
    small_nmea.write_text(_rmc(0) + "\n")
    base = _peak_kib(["gnss", "import", str(small_nmea), "--out", str(tmp_path / "s2.mcap")])
    peak = _peak_kib(["gnss", "import", str(nmea), "--out", str(tmp_path / "b2.mcap")])
    assert peak - base < 30 * 1024, (base, peak)
