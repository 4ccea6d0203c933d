"""NMEA 0183 captures decoded the way the serial source decodes them: fixes
as JSON objects, or a tlog recording of them. Streamed line by line (each
line at most ``MAX_LINE`` bytes), so a capture of any size is imported in
bounded memory; a byte-order mark and CRLF line ends are taken as they come;
the fixes' times go through :class:`logger.offline.timeline.Timeline`."""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import IO, Any

from logger.offline.timeline import Timeline, iso
from logger.runtime import bus
from logger.runtime.sources.nmea import GNSS_PERIOD_NS, fix_to_gnss
from processing.blocks import ChainBlock
from processing.nmea import NmeaDecoder
from schemas import encode, schema_for
from schemas.codec import block_to_msg
from storage.mcap_io import McapWriter

#: the longest line read as a sentence (NMEA allows 82 characters); a longer one is a rejected line
MAX_LINE = 4096
_BOM = b"\xef\xbb\xbf"
_iso = iso  # the name the tests know


def fix_record(fix: Any) -> dict[str, Any]:
    """One decoded fix as a JSON object: only what the sentences gave."""
    d: dict[str, Any] = {}
    if fix.time_utc_ns:
        d["time_utc"] = iso(fix.time_utc_ns)
    if fix.has_position:
        d["lat_deg"], d["lon_deg"] = fix.lat_deg, fix.lon_deg
    if fix.mode >= 3 and math.isfinite(fix.alt_m):
        d["alt_m"] = fix.alt_m
    d["fix_quality"] = fix.fix_quality if fix.has_position else 0
    d["mode"] = fix.mode
    if fix.satellites:
        d["satellites"] = fix.satellites
    for k in ("hdop", "speed_m_s", "track_deg"):
        v = getattr(fix, k)
        if math.isfinite(v):
            d[k] = v
    return d


class LineReader:
    """(line number, text) of a binary stream's lines, each at most
    ``max_bytes``: a longer one is skipped, without being held whole, and
    remembered in ``overlong``. A byte-order mark at the start is dropped."""

    def __init__(self, fh: IO[bytes], max_bytes: int = MAX_LINE) -> None:
        self.fh = fh
        self.max_bytes = max_bytes
        self.line = 0
        self.overlong: list[int] = []
        self.overlong_total = 0

    def __iter__(self) -> Iterator[tuple[int, str]]:
        fh, limit = self.fh, self.max_bytes
        while raw := fh.readline(limit):
            self.line += 1
            whole = not (len(raw) >= limit and not raw.endswith((b"\n", b"\r")))
            if self.line == 1 and raw.startswith(_BOM):
                raw = raw[len(_BOM) :]
            if not whole:
                while (rest := fh.readline(limit)) and not rest.endswith((b"\n", b"\r")):
                    pass
                self.overlong_total += 1
                if len(self.overlong) < 1000:
                    self.overlong.append(self.line)
                continue
            yield self.line, raw.decode("ascii", errors="replace")


def import_fixes(
    lines: Iterable[tuple[int, str]] | Iterable[str],
    out: Path | None,
    tractor: str,
    on_fix: Callable[[dict[str, Any]], None],
    timeline: Timeline | None = None,
) -> tuple[int, NmeaDecoder]:
    """Decode ``lines`` (text, or (line number, text) pairs); each fix to
    ``out`` (MCAP, on ``tlog/<tractor>/gnss/data``, opened at the first fix)
    when given, else to ``on_fix`` as its JSON object. A fix without a UTC
    date and time is placed one receiver period (100 ms) after the one
    before. (fixes, the decoder with its counts and rejects)."""
    dec = NmeaDecoder()
    tl = timeline or Timeline()
    writer: McapWriter | None = None
    key = bus.chain_key(tractor, "gnss")
    n = 0
    prev: int | None = None
    try:
        for i, item in enumerate(lines, 1):
            line_no, text = item if isinstance(item, tuple) else (i, item)
            fix = dec.feed(text, line_no)
            if fix is None:
                continue
            if out is not None:
                raw = fix.time_utc_ns or ((prev + GNSS_PERIOD_NS) if prev is not None else 0)
                if not fix.time_utc_ns:
                    tl.undated += 1
                prev = raw
                t = tl.place(raw)
                if writer is None:
                    writer = McapWriter(out, schema_for=schema_for)
                b = ChainBlock("gnss", n, t, GNSS_PERIOD_NS, 1, "nmea-import", tractor, gnss=fix_to_gnss(fix))
                writer.write(key, "tlog.v1.GnssFix", encode(block_to_msg(b)), t, t, n)
            else:
                on_fix(fix_record(fix))
            n += 1
    finally:
        if writer is not None:
            writer.close()
    return n, dec
