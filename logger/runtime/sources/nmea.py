"""GNSS over a serial line: NMEA 0183 (GGA, RMC, VTG, GNS, GLL; GSA and ZDA
kept for state) from a receiver on a serial device, one GNSS block per
position-bearing sentence. pyserial is imported only when this source is picked.

Options: ``port`` (e.g. ``/dev/ttyUSB0``), ``baud`` (default 115200). A line
with a bad checksum or a malformed field is counted and skipped
(``decoder.counts``, ``decoder.rejected`` with line numbers); it never stops
the source.
"""

from __future__ import annotations

import math
from typing import Any

from logger.runtime.clock import Clock, UtcClock
from logger.runtime.sources import Source, SourceError
from processing.blocks import GnssData, RawBlock
from processing.config import Config
from processing.nmea import NmeaDecoder, NmeaFix
from processing.validity import NOT_AVAILABLE

#: a receiver at 10 Hz
GNSS_PERIOD_NS = 100_000_000


def fix_to_gnss(fix: NmeaFix) -> GnssData:
    """A decoded NMEA state as tlog's GNSS sample (flagged when there is no position)."""
    return GnssData(
        time_utc_ns=fix.time_utc_ns or 0,
        lat_deg=fix.lat_deg if fix.has_position else math.nan,
        lon_deg=fix.lon_deg if fix.has_position else math.nan,
        alt_m=fix.alt_m if fix.mode >= 3 else math.nan,
        fix_quality=fix.fix_quality if fix.has_position else 0,
        satellites=fix.satellites,
        hdop=fix.hdop,
        speed_m_s=fix.speed_m_s,
        track_deg=fix.track_deg,
        flags=0 if fix.has_position else NOT_AVAILABLE,
        nmea=[fix.sentence],
    )


#: the longest line the receiver may send before a line end (NMEA allows 82 characters)
MAX_LINE_BYTES = 4096

class NmeaSerialSource(Source):
    """A GNSS receiver's NMEA output on a serial device."""

    name = "nmea"

    def __init__(
        self, config: Config, port: str = "", baud: int = 115200, clock: Clock | None = None, **options: Any
    ) -> None:
        super().__init__(config, port=port, baud=baud, **options)
        if not port:
            raise SourceError("source 'nmea' needs a serial port (option port, e.g. /dev/ttyUSB0)")
        try:
            import serial
        except ImportError as exc:  # pragma: no cover - pyserial is a dependency
            raise SourceError(f"source 'nmea' needs pyserial: {exc}") from None
        try:
            self._serial = serial.Serial(port, baudrate=int(baud), timeout=0.1)
        except (serial.SerialException, OSError, ValueError) as exc:
            raise SourceError(f"GNSS receiver on {port!r} cannot be opened: {exc}") from None
        self.port = port
        self.clock = clock or UtcClock()
        self.decoder = NmeaDecoder()
        self.lines = 0
        self._buf = b""

    def read(self, timeout_s: float | None = None) -> list[RawBlock]:
        self._serial.timeout = 0.1 if timeout_s is None else timeout_s
        chunk = self._serial.read(max(1, self._serial.in_waiting))
        if not chunk:
            return []
        self._buf += chunk
        *lines, self._buf = self._buf.split(b"\n")
        if len(self._buf) > MAX_LINE_BYTES:  # a stream without line ends (a wrong baud rate): bounded
            self.lines += 1
            self.decoder.counts["malformed"] = self.decoder.counts.get("malformed", 0) + 1
            self.decoder.rejected.append((self.lines, f"malformed: no line end in {len(self._buf)} bytes"))
            self.decoder.rejected_total += 1
            self._buf = b""
        out = []
        for raw in lines:
            self.lines += 1
            fix = self.decoder.feed(raw.decode("ascii", errors="replace"), self.lines)
            if fix is not None:
                out.append(RawBlock("gnss", self.clock.now_ns(), GNSS_PERIOD_NS, {}, gnss=fix_to_gnss(fix)))
        return out

    @property
    def chains(self) -> list[str]:
        return ["gnss"]

    def close(self) -> None:
        self._serial.close()

    @classmethod
    def usable(cls) -> tuple[bool, str]:
        try:
            import serial.tools.list_ports
        except ImportError as exc:
            return False, f"pyserial missing: {exc}"
        ports = [p.device for p in serial.tools.list_ports.comports()]
        return True, f"serial ports here: {', '.join(ports) or 'none found'}"
