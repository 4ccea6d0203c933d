"""CAN captures as text: an oscilloscope's serial-bus export (Keysight), a
J1939 logger's export (PolyCAN-style: time, PGN, priority, source,
destination, data) and Linux ``candump`` logs. Each reader yields frames and
reports damaged rows with their line numbers instead of stopping.

Files are read line by line, each line at most ``MAX_LINE`` characters (a
longer one is a damaged row), so a capture of any size is imported in
bounded memory; a byte-order mark and CRLF line ends are taken as they come.
Columns are found by their names in the header, so extra columns (and their
order) do not matter; a row short of a column the format needs is a damaged
row. A header without a column the format needs is :class:`CaptureError`:
the file is not that format.
"""

from __future__ import annotations

import csv
import math
import re
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from typing import IO, Any, cast

from processing.errors import TlogError
from processing.j1939 import make_id

FORMATS = ("keysight", "polycan", "candump")
#: the longest line read as a row; a longer one is reported and skipped (a file without line ends, say)
MAX_LINE = 65536
#: damaged rows remembered with their line numbers (all are counted)
REJECTS_KEPT = 1000
#: the largest time a capture can carry, ns (about 146 years)
MAX_ABS_NS = 1 << 62


class CaptureError(TlogError, ValueError):
    """A file that is not a capture of the format asked for (its header)."""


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
    #: (line, why) of the first ``REJECTS_KEPT`` damaged rows
    rejected: list[tuple[int, str]] = field(default_factory=list)
    #: damaged rows in all
    rejected_total: int = 0
    #: the line being read (for a message about it)
    line: int = 0

    def reject(self, line: int, why: str) -> None:
        self.rejected_total += 1
        if len(self.rejected) < REJECTS_KEPT:
            self.rejected.append((line, why))


_TIME_UNITS = {"s": 1_000_000_000, "ms": 1_000_000, "us": 1_000, "µs": 1_000, "ns": 1}


def _time_ns(text: str, default_unit: str) -> int:
    m = re.fullmatch(r"\s*([-+0-9.eE]+)\s*([a-zµ]*)\s*", text)
    if not m:
        raise ValueError(f"time {text!r}")
    unit = m.group(2) or default_unit
    if unit not in _TIME_UNITS:
        raise ValueError(f"time unit {unit!r}")
    v = float(m.group(1)) * _TIME_UNITS[unit]
    if not math.isfinite(v) or abs(v) >= MAX_ABS_NS:
        raise ValueError(f"time {text.strip()!r} out of range")
    return round(v)


def _secs_ns(text: str) -> int:
    """Decimal seconds to ns without a float's rounding (candump has microseconds)."""
    t = text.strip()
    sign = -1 if t.startswith("-") else 1
    whole, _, frac = t.lstrip("+-").partition(".")
    if not whole.isdigit() or (frac and not frac.isdigit()) or len(whole) > 12:
        raise ValueError(f"time {text!r}")
    return sign * (int(whole) * 1_000_000_000 + int((frac + "000000000")[:9]))


def _bytes(text: str, dlc: int | None = None) -> bytes:
    tokens = text.split()
    if any(len(t) != 2 for t in tokens):
        raise ValueError(f"data {text.strip()[:60]!r}: bytes run together")
    data = bytes(int(t, 16) for t in tokens)
    if dlc is not None and len(data) != dlc:
        raise ValueError(f"data has {len(data)} bytes, DLC says {dlc}")
    if len(data) > 8:
        raise ValueError(f"{len(data)} data bytes in a classic CAN frame")
    return data


def _ident(text: str) -> int:
    can_id = int(text, 16)
    if not 0 <= can_id <= 0x1FFFFFFF:
        raise ValueError(f"identifier {text!r} beyond 29 bits")
    return can_id


def _field(x: str, lo: int, hi: int, what: str) -> int:
    v = int(x)
    if not lo <= v <= hi:
        raise ValueError(f"{what} {v} outside {lo}-{hi}")
    return v


def bounded_lines(fh: IO[str], rep: CaptureReport, max_chars: int = MAX_LINE) -> Iterator[tuple[int, str]]:
    """(line number, text) of each line of ``fh``, a line longer than
    ``max_chars`` reported as damaged and skipped without being held whole."""
    n = 0
    while True:
        line = fh.readline(max_chars)
        if not line:
            return
        n += 1
        rep.line = n
        if len(line) >= max_chars and not line.endswith(("\n", "\r")):
            while (rest := fh.readline(max_chars)) and not rest.endswith(("\n", "\r")):
                pass
            rep.rows += 1
            rep.reject(n, f"line longer than {max_chars} characters")
            continue
        yield n, line


def _numbered(lines: Iterable[str] | Iterator[tuple[int, str]]) -> Iterator[tuple[int, str]]:
    """Lines as (line number, text): :func:`bounded_lines`' pairs as they are, plain text numbered from 1."""
    for n, item in enumerate(cast(Iterable[Any], lines), 1):
        yield item if isinstance(item, tuple) else (n, item)


def _row(text: str) -> list[str]:
    """One CSV line's cells (a NUL byte or a broken quote is a damaged row, never an exception)."""
    if "\0" in text:
        raise ValueError("NUL byte in the row")
    try:
        return next(csv.reader([text]), [])
    except csv.Error as exc:
        raise ValueError(f"not a CSV row: {exc}") from None


def _csv_frames(
    lines: Iterable[str] | Iterator[tuple[int, str]],
    rep: CaptureReport,
    need: tuple[str, ...],
    optional: tuple[str, ...],
    what: str,
    parse: Callable[[int, dict[str, str]], CaptureFrame],
) -> Iterator[CaptureFrame]:
    """Rows of a CSV export after its header, cells found by the header's
    column names; a row ``parse`` rejects is reported with its line number."""
    it = _numbered(lines)
    head: list[str] | None = None
    for _n, text in it:
        if not text.strip():
            continue
        try:
            head = [h.strip().lstrip("\ufeff").lower() for h in _row(text)]
        except ValueError as exc:
            raise CaptureError(f"not a {what}: {exc}") from None
        break
    if head is None:
        return  # an empty file: no frames
    cols = {name: head.index(name) for name in (*need, *optional) if name in head}
    missing = [c for c in need if c not in cols]
    if missing:
        raise CaptureError(
            f"not a {what}: no {', '.join(repr(c) for c in missing)} column "
            f"(header: {', '.join(h for h in head if h)[:200]})"
        )
    width = max(cols[c] for c in need) + 1
    for n, text in it:
        if not text.strip():
            continue
        rep.rows += 1
        try:
            row = _row(text)
            if len(row) < width:
                raise ValueError(f"{len(row)} columns, {width} needed")
            frame = parse(n, {c: row[i].strip() if i < len(row) else "" for c, i in cols.items()})
        except ValueError as exc:
            rep.reject(n, str(exc))
            continue
        rep.frames += 1
        yield frame


def _keysight_row(n: int, c: dict[str, str]) -> CaptureFrame:
    ident, kind, dlc = c["id"], c.get("type", ""), c.get("dlc", "")
    if not ident:
        raise ValueError("no identifier")
    if kind and kind != "Data":
        raise ValueError(f"frame type {kind!r}")
    can_id = _ident(ident)
    return CaptureFrame(
        n,
        _time_ns(c["time"], "s"),
        can_id,
        len(ident) > 3 or can_id > 0x7FF,
        _bytes(c["data"], _field(dlc, 0, 64, "DLC") if dlc else None),
    )


def _polycan_row(n: int, c: dict[str, str]) -> CaptureFrame:
    pgn, prio, src, dst = c["pgn"], c["priority"], c["source"], c.get("destination", "")
    if not (pgn and prio and src):
        raise ValueError("pgn, priority or source missing")
    can_id = make_id(
        _field(prio, 0, 7, "priority"),
        _field(pgn, 0, 0x3FFFF, "PGN"),
        _field(src, 0, 255, "source"),
        _field(dst, 0, 255, "destination") if dst else 255,
    )
    return CaptureFrame(n, _time_ns(c["time"], "ms"), can_id, True, _bytes(c["data"]))


def read_keysight(lines: Iterable[str] | Iterator[tuple[int, str]], rep: CaptureReport) -> Iterator[CaptureFrame]:
    """``Marked,Time,Serial Bus,ID,Type,DLC,Data,CRC,Errors`` (ID in hex; Time
    in s unless a unit follows, negative before the trigger)."""
    return _csv_frames(
        lines, rep, ("time", "id", "data"), ("type", "dlc"), "Keysight serial-bus export", _keysight_row
    )


def read_polycan(lines: Iterable[str] | Iterator[tuple[int, str]], rep: CaptureReport) -> Iterator[CaptureFrame]:
    """``,time,pgn,priority,source,destination,data,description`` (time in ms, decimal fields)."""
    return _csv_frames(
        lines, rep, ("time", "pgn", "priority", "source", "data"), ("destination",), "J1939 logger export",
        _polycan_row,
    )  # fmt: skip


_CANDUMP_LOG = re.compile(r"\(\s*(-?[0-9.]+)\)\s+(\S+)\s+([0-9A-Fa-f]+)#([0-9A-Fa-f]*)\s*$")
_CANDUMP_TXT = re.compile(
    r"\s*(?:\(\s*(-?[0-9.]+)\)\s+)?(\S+)\s+([0-9A-Fa-f]+)\s+\[(\d)\]\s+((?:[0-9A-Fa-f]{2}\s*)*)$"
)


def read_candump(lines: Iterable[str] | Iterator[tuple[int, str]], rep: CaptureReport) -> Iterator[CaptureFrame]:
    """``candump -l`` (``(t) can0 18FEF200#00112233``) or its printed form
    (``(t) can0 18FEF200 [8] 00 11 22 ...``, the time optional)."""
    for n, line in _numbered(lines):
        line = line.lstrip("\ufeff")
        if not line.strip():
            continue
        rep.rows += 1
        try:
            if "\0" in line:
                raise ValueError("NUL byte in the line")
            m = _CANDUMP_LOG.match(line)
            if m:
                t, ident, hexdata = m.group(1), m.group(3), m.group(4)
                if len(hexdata) % 2:
                    raise ValueError(f"odd number of hex digits {hexdata[:40]!r}")
                data = bytes.fromhex(hexdata)
            else:
                m2 = _CANDUMP_TXT.match(line)
                if not m2:
                    raise ValueError(f"not a candump line: {line.strip()[:60]!r}")
                t, ident = m2.group(1) or "0", m2.group(3)
                data = _bytes(m2.group(5), int(m2.group(4)))
            if len(data) > 8:
                raise ValueError(f"{len(data)} data bytes in a classic CAN frame")
            frame = CaptureFrame(n, _secs_ns(t), _ident(ident), len(ident) > 3, data)
        except ValueError as exc:
            rep.reject(n, str(exc))
            continue
        rep.frames += 1
        yield frame


READERS = {"keysight": read_keysight, "polycan": read_polycan, "candump": read_candump}


def read_capture(
    lines: Iterable[str] | Iterator[tuple[int, str]], fmt: str, rep: CaptureReport
) -> Iterator[CaptureFrame]:
    """Frames of a capture in ``fmt`` (one of :data:`FORMATS`): plain lines, or
    :func:`bounded_lines`' (line number, text) pairs."""
    if fmt not in READERS:
        raise ValueError(f"unknown CAN capture format {fmt!r} (formats: {', '.join(FORMATS)})")
    return READERS[fmt](lines, rep)
