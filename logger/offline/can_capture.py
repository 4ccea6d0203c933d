"""CAN captures as text: an oscilloscope's serial-bus export (Keysight), a
J1939 logger's export (PolyCAN-style: time, PGN, priority, source,
destination, data) and Linux ``candump`` logs. Each reader yields frames and
reports damaged rows with their line numbers instead of stopping."""

from __future__ import annotations

import csv
import re
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field

from processing.j1939 import make_id

FORMATS = ("keysight", "polycan", "candump")


@dataclass(frozen=True)
class CaptureFrame:
    line: int
    t_ns: int
    can_id: int
    extended: bool
    data: bytes


@dataclass
class CaptureReport:
    rows: int = 0
    frames: int = 0
    rejected: list[tuple[int, str]] = field(default_factory=list)


_TIME_UNITS = {"s": 1_000_000_000, "ms": 1_000_000, "us": 1_000, "µs": 1_000, "ns": 1}


def _time_ns(text: str, default_unit: str) -> int:
    m = re.fullmatch(r"\s*([-+0-9.eE]+)\s*([a-zµ]*)\s*", text)
    if not m:
        raise ValueError(f"time {text!r}")
    unit = m.group(2) or default_unit
    if unit not in _TIME_UNITS:
        raise ValueError(f"time unit {unit!r}")
    return round(float(m.group(1)) * _TIME_UNITS[unit])


def _secs_ns(text: str) -> int:
    """Decimal seconds to ns without a float's rounding (candump has microseconds)."""
    whole, _, frac = text.strip().partition(".")
    if not whole.isdigit() or (frac and not frac.isdigit()):
        raise ValueError(f"time {text!r}")
    return int(whole) * 1_000_000_000 + int((frac + "000000000")[:9])


def _bytes(text: str, dlc: int | None = None) -> bytes:
    tokens = text.split()
    if any(len(t) != 2 for t in tokens):
        raise ValueError(f"data {text.strip()!r}: bytes run together")
    data = bytes(int(t, 16) for t in tokens)
    if dlc is not None and len(data) != dlc:
        raise ValueError(f"data has {len(data)} bytes, DLC says {dlc}")
    if len(data) > 8:
        raise ValueError(f"{len(data)} data bytes in a classic CAN frame")
    return data


def _csv_frames(
    lines: Iterable[str],
    rep: CaptureReport,
    header: list[str],
    first: int,
    what: str,
    parse: Callable[[int, list[str]], CaptureFrame],
) -> Iterator[CaptureFrame]:
    """Rows of a CSV export after its header; a row ``parse`` rejects is reported with its line number."""
    rows = csv.reader(lines)
    head = next(rows, None)
    if head is None or [h.strip() for h in head[first : first + len(header)]] != header:
        rep.rejected.append((1, f"not a {what} header: {head}"))
        return
    for n, row in enumerate(rows, 2):
        rep.rows += 1
        try:
            if len(row) < 7:
                raise ValueError(f"{len(row)} columns")
            frame = parse(n, row)
        except ValueError as exc:
            rep.rejected.append((n, str(exc)))
            continue
        rep.frames += 1
        yield frame


def _keysight_row(n: int, row: list[str]) -> CaptureFrame:
    _m, t, _bus, ident, kind, dlc, data = (c.strip() for c in row[:7])
    if not ident:
        raise ValueError("no identifier")
    if kind and kind != "Data":
        raise ValueError(f"frame type {kind!r}")
    can_id = int(ident, 16)
    return CaptureFrame(
        n, _time_ns(t, "s"), can_id, len(ident) > 3 or can_id > 0x7FF, _bytes(data, int(dlc) if dlc else None)
    )


def _polycan_row(n: int, row: list[str]) -> CaptureFrame:
    t, pgn, prio, src, dst = (row[i].strip() for i in range(1, 6))
    if not (pgn and prio and src):
        raise ValueError("pgn, priority or source missing")
    can_id = make_id(int(prio), int(pgn), int(src), int(dst) if dst else 255)
    return CaptureFrame(n, _time_ns(t, "ms"), can_id, True, _bytes(row[6]))


def read_keysight(lines: Iterable[str], rep: CaptureReport) -> Iterator[CaptureFrame]:
    """``Marked,Time,Serial Bus,ID,Type,DLC,Data,CRC,Errors`` (ID in hex)."""
    header = ["Marked", "Time", "Serial Bus", "ID", "Type", "DLC", "Data"]
    return _csv_frames(lines, rep, header, 0, "Keysight serial-bus export", _keysight_row)


def read_polycan(lines: Iterable[str], rep: CaptureReport) -> Iterator[CaptureFrame]:
    """``,time,pgn,priority,source,destination,data,description`` (time in ms, decimal fields)."""
    header = ["time", "pgn", "priority", "source", "destination", "data"]
    return _csv_frames(lines, rep, header, 1, "J1939 logger export", _polycan_row)


_CANDUMP_LOG = re.compile(r"\(\s*([0-9.]+)\)\s+(\S+)\s+([0-9A-Fa-f]+)#([0-9A-Fa-f]*)\s*$")
_CANDUMP_TXT = re.compile(r"\s*(?:\(\s*([0-9.]+)\)\s+)?(\S+)\s+([0-9A-Fa-f]+)\s+\[(\d)\]\s+((?:[0-9A-Fa-f]{2}\s*)*)$")


def read_candump(lines: Iterable[str], rep: CaptureReport) -> Iterator[CaptureFrame]:
    """``candump -l`` (``(t) can0 18FEF200#00112233``) or its printed form
    (``(t) can0 18FEF200 [8] 00 11 22 ...``, the time optional)."""
    for n, line in enumerate(lines, 1):
        if not line.strip():
            continue
        rep.rows += 1
        try:
            m = _CANDUMP_LOG.match(line)
            if m:
                t, ident, hexdata = m.group(1), m.group(3), m.group(4)
                if len(hexdata) % 2:
                    raise ValueError(f"odd number of hex digits {hexdata!r}")
                data = bytes.fromhex(hexdata)
            else:
                m2 = _CANDUMP_TXT.match(line)
                if not m2:
                    raise ValueError(f"not a candump line: {line.strip()[:60]!r}")
                t, ident = m2.group(1) or "0", m2.group(3)
                data = _bytes(m2.group(5), int(m2.group(4)))
            if len(data) > 8:
                raise ValueError(f"{len(data)} data bytes in a classic CAN frame")
            frame = CaptureFrame(n, _secs_ns(t), int(ident, 16), len(ident) > 3, data)
        except ValueError as exc:
            rep.rejected.append((n, str(exc)))
            continue
        rep.frames += 1
        yield frame


READERS = {"keysight": read_keysight, "polycan": read_polycan, "candump": read_candump}


def read_capture(lines: Iterable[str], fmt: str, rep: CaptureReport) -> Iterator[CaptureFrame]:
    """Frames of a capture in ``fmt`` (one of :data:`FORMATS`)."""
    if fmt not in READERS:
        raise ValueError(f"unknown CAN capture format {fmt!r} (formats: {', '.join(FORMATS)})")
    return READERS[fmt](lines, rep)
