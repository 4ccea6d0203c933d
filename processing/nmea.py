"""NMEA 0183 sentences: checksum and formatting (the simulated receiver's output)."""

from __future__ import annotations

import math
from functools import reduce


def checksum(body: str) -> str:
    """The two-digit hex XOR checksum of the text between '$' and '*'."""
    return f"{reduce(lambda a, c: a ^ ord(c), body, 0):02X}"


def sentence(body: str) -> str:
    """A complete sentence: $body*CS."""
    return f"${body}*{checksum(body)}"


def _latlon(value: float, is_lat: bool) -> tuple[str, str]:
    hemi = ("N" if value >= 0 else "S") if is_lat else ("E" if value >= 0 else "W")
    v = abs(value)
    deg = int(v)
    minutes = (v - deg) * 60.0
    if is_lat:
        return f"{deg:02d}{minutes:011.8f}", hemi
    return f"{deg:03d}{minutes:011.8f}", hemi


def _utc(t_utc_ns: int) -> str:
    s = (t_utc_ns // 1_000_000) / 1000.0
    day = s % 86400.0
    h, rem = divmod(day, 3600.0)
    m, sec = divmod(rem, 60.0)
    return f"{int(h):02d}{int(m):02d}{sec:05.2f}"


def format_gga(
    t_utc_ns: int,
    lat_deg: float,
    lon_deg: float,
    alt_m: float,
    quality: int,
    satellites: int,
    hdop: float,
    geoid_m: float = 45.0,
    talker: str = "GN",
) -> str:
    """A GGA sentence (fix data); empty position fields without a fix."""
    if quality == 0 or not math.isfinite(lat_deg):
        body = f"{talker}GGA,{_utc(t_utc_ns)},,,,,0,{satellites:02d},,,M,,M,,"
        return sentence(body)
    la, ns = _latlon(lat_deg, True)
    lo, ew = _latlon(lon_deg, False)
    body = (
        f"{talker}GGA,{_utc(t_utc_ns)},{la},{ns},{lo},{ew},{quality},{satellites:02d},{hdop:.1f},"
        f"{alt_m - geoid_m:.3f},M,{geoid_m:.3f},M,,"
    )
    return sentence(body)


def format_vtg(track_deg: float, speed_m_s: float, talker: str = "GN") -> str:
    """A VTG sentence (track and ground speed)."""
    if not math.isfinite(speed_m_s):
        return sentence(f"{talker}VTG,,T,,M,,N,,K,N")
    kn = speed_m_s * 3600.0 / 1852.0
    return sentence(f"{talker}VTG,{track_deg:.2f},T,,M,{kn:.3f},N,{speed_m_s * 3.6:.3f},K,D")
