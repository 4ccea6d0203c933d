"""NMEA 0183 sentences: checksum and formatting (the simulated receiver's
output), and parsing a receiver's GGA, RMC, VTG, GNS, GLL, GSA and ZDA into
fixes. Pure: text in, numbers out."""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field
from functools import reduce

from processing.errors import TlogError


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


# -- parsing --------------------------------------------------------------------

#: talkers tlog accepts: GPS, any GNSS, GLONASS, Galileo, BeiDou
TALKERS = frozenset({"GP", "GN", "GL", "GA", "GB"})
#: GGA quality -> gpsd's TPV status (1 GPS, 2 DGPS, 3 RTK fixed, 4 RTK float, 5 dead reckoning)
STATUS_OF_QUALITY = {1: 1, 2: 2, 3: 2, 4: 3, 5: 4, 6: 5}
#: RMC/GNS mode indicator -> GGA quality
QUALITY_OF_MODE = {"A": 1, "D": 2, "P": 3, "R": 4, "F": 5, "E": 6}
KNOT_M_S = 1852.0 / 3600.0
_DAY_NS = 86_400 * 1_000_000_000
#: bad lines a decoder remembers with their line numbers (a receiver's stream is endless)
REJECTS_KEPT = 1000


class NmeaError(TlogError, ValueError):
    """A line that is not a usable NMEA sentence; ``kind`` says why for the counts."""

    def __init__(self, kind: str, why: str) -> None:
        super().__init__(why)
        self.kind = kind


def split_sentence(line: str) -> tuple[str, str, list[str]]:
    """(talker, type, fields) of a checked sentence; raises :class:`NmeaError`."""
    s = line.strip()
    if not s.startswith("$"):
        raise NmeaError("malformed", "does not start with '$'")
    star = s.rfind("*")
    if star < 0:
        raise NmeaError("malformed", "no '*' checksum")
    body, cs = s[1:star], s[star + 1 :]
    if len(cs) != 2 or checksum(body) != cs.upper():
        raise NmeaError("checksum", f"checksum {cs!r}, computed {checksum(body)}")
    fields = body.split(",")
    head = fields[0]
    if len(head) != 5:
        if head.startswith("P"):
            raise NmeaError("unsupported", f"proprietary sentence {head}")
        raise NmeaError("malformed", f"address field {head!r}")
    return head[:2], head[2:], fields[1:]


def _f(x: str) -> float:
    return float(x) if x else math.nan


def _latlon_field(v: str, hemi: str, is_lat: bool) -> float:
    if not v or not hemi:
        return math.nan
    deg_len = 2 if is_lat else 3
    if "." in v and v.index(".") < deg_len + 2:
        raise NmeaError("malformed", f"coordinate {v!r}")
    d = float(v[:deg_len])
    m = float(v[deg_len:])
    if m >= 60.0:
        raise NmeaError("malformed", f"minutes {m} >= 60 in {v!r}")
    out = d + m / 60.0
    if hemi in ("S", "W"):
        out = -out
    elif hemi not in ("N", "E"):
        raise NmeaError("malformed", f"hemisphere {hemi!r}")
    if abs(out) > (90.0 if is_lat else 180.0):
        raise NmeaError("malformed", f"coordinate {out} out of range")
    return out


def _tod_ns(v: str) -> int | None:
    """hhmmss.sss -> ns since midnight."""
    if not v:
        return None
    if len(v) < 6 or not v[:6].isdigit():
        raise NmeaError("malformed", f"time {v!r}")
    h, m = int(v[:2]), int(v[2:4])
    sec = float(v[4:])
    if h > 23 or m > 59 or sec >= 61:
        raise NmeaError("malformed", f"time {v!r}")
    return (h * 3600 + m * 60) * 1_000_000_000 + round(sec * 1e9)


def _date_ns(ddmmyy: str) -> int | None:
    if len(ddmmyy) != 6 or not ddmmyy.isdigit():
        return None
    import datetime as _dt

    d, mo, y = int(ddmmyy[:2]), int(ddmmyy[2:4]), int(ddmmyy[4:])
    try:
        day = _dt.date(2000 + y if y < 80 else 1900 + y, mo, d)
    except ValueError:
        raise NmeaError("malformed", f"date {ddmmyy!r}") from None
    return (day - _dt.date(1970, 1, 1)).days * _DAY_NS


@dataclass
class NmeaFix:
    """The receiver's state after a sentence (NaN / 0 where not yet known)."""

    time_utc_ns: int | None = None
    lat_deg: float = math.nan
    lon_deg: float = math.nan
    alt_m: float = math.nan
    fix_quality: int = 0
    satellites: int = 0
    hdop: float = math.nan
    speed_m_s: float = math.nan
    track_deg: float = math.nan
    #: gpsd's mode: 1 no fix, 2 two-dimensional, 3 three-dimensional
    mode: int = 1
    sentence: str = ""

    @property
    def has_position(self) -> bool:
        return self.mode >= 2 and math.isfinite(self.lat_deg) and math.isfinite(self.lon_deg)

    @property
    def status(self) -> int:
        """gpsd's TPV status (0 unknown/no fix, 1 GPS, 2 DGPS, 3 RTK fixed, 4 RTK float)."""
        return STATUS_OF_QUALITY.get(self.fix_quality, 0) if self.mode >= 2 else 0


@dataclass
class NmeaDecoder:
    """Sentences in, receiver state out. Each position-bearing sentence (GGA,
    RMC, GNS, GLL) updates the state and returns it; VTG, GSA and ZDA update it
    and return None; anything else is counted. Bad lines are counted by kind
    and remembered with their line numbers; nothing raises."""

    state: NmeaFix = field(default_factory=NmeaFix)
    counts: dict[str, int] = field(default_factory=dict)
    #: (line number, why) of the newest ``REJECTS_KEPT`` bad lines (``rejected_total`` counts them all)
    rejected: deque[tuple[int, str]] = field(default_factory=lambda: deque(maxlen=REJECTS_KEPT))
    rejected_total: int = 0
    _date_ns: int | None = None
    _alt_known: bool = False

    def _count(self, kind: str) -> None:
        self.counts[kind] = self.counts.get(kind, 0) + 1

    def feed(self, line: str, line_no: int = 0) -> NmeaFix | None:
        """One line of text; the new state when it carried a position."""
        if not line.strip() or line.lstrip().startswith("#"):
            return None
        try:
            talker, kind, f = split_sentence(line)
            if talker not in TALKERS:
                raise NmeaError("unsupported", f"talker {talker!r}")
            handler = getattr(self, f"_{kind.lower()}", None)
            if handler is None:
                raise NmeaError("unsupported", f"sentence type {kind}")
            out: NmeaFix | None = handler(f)
        except NmeaError as exc:
            self._count(exc.kind)
            if exc.kind != "unsupported":
                self.rejected.append((line_no, f"{exc.kind}: {exc}"))
                self.rejected_total += 1
            return None
        except (ValueError, IndexError, ArithmeticError) as exc:
            self._count("malformed")
            self.rejected.append((line_no, f"malformed: {exc}"))
            self.rejected_total += 1
            return None
        self._count("accepted")
        if out is not None:
            out.sentence = line.strip()
        return out

    def _time(self, tod: str) -> None:
        t = _tod_ns(tod)
        if t is not None and self._date_ns is not None:
            self.state.time_utc_ns = self._date_ns + t

    def _new(self) -> NmeaFix:
        s = self.state
        self.state = NmeaFix(
            s.time_utc_ns,
            s.lat_deg,
            s.lon_deg,
            s.alt_m,
            s.fix_quality,
            s.satellites,
            s.hdop,
            s.speed_m_s,
            s.track_deg,
            s.mode,
        )
        return self.state

    def _gga(self, f: list[str]) -> NmeaFix:
        if len(f) < 14:
            raise NmeaError("malformed", f"GGA with {len(f)} fields")
        return self._fix(f, int(f[5]) if f[5] else 0)

    def _gns(self, f: list[str]) -> NmeaFix:
        if len(f) < 12:
            raise NmeaError("malformed", f"GNS with {len(f)} fields")
        return self._fix(f, max((QUALITY_OF_MODE.get(c, 0) for c in f[5]), default=0))

    def _fix(self, f: list[str], quality: int) -> NmeaFix:
        """GGA and GNS share their layout: time, lat, N/S, lon, E/W, quality or
        modes, satellites, HDOP, MSL altitude."""
        s = self._new()
        self._time(f[0])
        s.fix_quality = quality
        s.satellites = int(f[6]) if f[6] else 0
        s.hdop = _f(f[7])
        if quality == 0:
            s.mode = 1
            return s
        s.lat_deg, s.lon_deg = _latlon_field(f[1], f[2], True), _latlon_field(f[3], f[4], False)
        s.alt_m = _f(f[8])
        self._alt_known = math.isfinite(s.alt_m)
        s.mode = 3 if self._alt_known else 2
        return s

    def _rmc(self, f: list[str]) -> NmeaFix:
        if len(f) < 11:
            raise NmeaError("malformed", f"RMC with {len(f)} fields")
        s = self._new()
        d = _date_ns(f[8])
        if d is not None:
            self._date_ns = d
        self._time(f[0])
        if f[1] != "A":
            s.mode = 1
            return s
        s.lat_deg, s.lon_deg = _latlon_field(f[2], f[3], True), _latlon_field(f[4], f[5], False)
        s.speed_m_s = _f(f[6]) * KNOT_M_S
        s.track_deg = _f(f[7])
        if s.fix_quality == 0 and len(f) > 11:
            s.fix_quality = QUALITY_OF_MODE.get(f[11][:1], 1)
        elif s.fix_quality == 0:
            s.fix_quality = 1
        s.mode = max(s.mode, 3 if self._alt_known else 2)
        return s

    def _gll(self, f: list[str]) -> NmeaFix:
        if len(f) < 6:
            raise NmeaError("malformed", f"GLL with {len(f)} fields")
        s = self._new()
        self._time(f[4])
        if f[5] != "A":
            s.mode = 1
            return s
        s.lat_deg, s.lon_deg = _latlon_field(f[0], f[1], True), _latlon_field(f[2], f[3], False)
        s.mode = max(s.mode, 2)
        return s

    def _vtg(self, f: list[str]) -> None:
        if len(f) < 8:
            raise NmeaError("malformed", f"VTG with {len(f)} fields")
        track = float(f[0]) if f[0] else None
        speed = float(f[6]) / 3.6 if f[6] else None
        s = self._new()  # a fix handed out earlier is never changed
        if track is not None:
            s.track_deg = track
        if speed is not None:
            s.speed_m_s = speed

    def _gsa(self, f: list[str]) -> None:
        if len(f) < 17:
            raise NmeaError("malformed", f"GSA with {len(f)} fields")

    def _zda(self, f: list[str]) -> None:
        if len(f) < 4 or not (f[1] and f[2] and f[3]):
            raise NmeaError("malformed", "ZDA without a date")
        d = _date_ns(f"{int(f[1]):02d}{int(f[2]):02d}{int(f[3]) % 100:02d}")
        if d is not None:
            self._date_ns = d
        self._new()
        self._time(f[0])
