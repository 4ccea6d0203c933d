"""NMEA 0183 captures decoded the way the serial source decodes them: fixes
as JSON objects, or a tlog recording of them."""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

from logger.runtime import bus
from logger.runtime.sources.nmea import GNSS_PERIOD_NS, fix_to_gnss
from processing.blocks import ChainBlock
from processing.nmea import NmeaDecoder
from schemas import encode, schema_for
from schemas.codec import block_to_msg
from storage.mcap_io import McapWriter


def _iso(t_ns: int) -> str:
    s, ns = divmod(t_ns, 1_000_000_000)
    return time.strftime("%Y-%m-%dT%H:%M:%S", time.gmtime(s)) + f".{ns // 1_000_000:03d}Z"


def fix_record(fix: Any) -> dict[str, Any]:
    """One decoded fix as a JSON object: only what the sentences gave."""
    d: dict[str, Any] = {}
    if fix.time_utc_ns:
        d["time_utc"] = _iso(fix.time_utc_ns)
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


def import_fixes(
    lines: Iterable[str], out: Path | None, tractor: str, on_fix: Callable[[dict[str, Any]], None]
) -> tuple[int, NmeaDecoder]:
    """Decode ``lines``; each fix to ``out`` (MCAP, on ``tlog/<tractor>/gnss/data``)
    when given, else to ``on_fix`` as its JSON object. (fixes, the decoder with its counts and rejects)."""
    dec = NmeaDecoder()
    writer = McapWriter(out, schema_for=schema_for) if out is not None else None
    key = bus.chain_key(tractor, "gnss")
    n = 0
    try:
        for i, line in enumerate(lines, 1):
            fix = dec.feed(line, i)
            if fix is None:
                continue
            if writer is not None:
                t = fix.time_utc_ns or i
                b = ChainBlock("gnss", n, t, GNSS_PERIOD_NS, 1, "nmea-import", tractor, gnss=fix_to_gnss(fix))
                writer.write(key, "tlog.v1.GnssFix", encode(block_to_msg(b)), t, t, n)
            else:
                on_fix(fix_record(fix))
            n += 1
    finally:
        if writer is not None:
            writer.close()
    return n, dec
