"""The acquisition board's frame protocol (tlog board protocol, version 1):
what a microcontroller streams over USB serial, and a parser that finds frames
in a byte stream, checks them and resynchronises after garbage. Pure.

A frame, all fields little-endian::

    offset size  field
     0      2    sync, 0xA5 0x5A
     2      1    protocol version, 1
     3      1    frame type, 1 = samples
     4      2    payload length in bytes (N)
     6      4    sequence number, +1 per frame, wrapping at 2^32
    10      8    board time of the first sample, ns since the board started
    18      4    sample period, ns (all channels sampled together)
    22      1    samples per channel in this frame (S, 1..255)
    23      1    ADC channels (A)
    24      1    pulse counters (C)
    25      1    flags: bit 0 supply and excitation measured
    26      N    payload: A x S int32 ADC codes (channel after channel),
                 C x S uint32 running pulse counters (channel after channel),
                 float32 supply volts, float32 bridge excitation volts
    26+N    2    CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF) of bytes 2 .. 25+N

N is therefore 4*A*S + 4*C*S + 8. Counters count up and wrap at 2^32; the
source unwraps them. The host never writes to the board.
"""

from __future__ import annotations

import binascii
import math
import struct
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

SYNC = b"\xa5\x5a"
VERSION = 1
TYPE_SAMPLES = 1
HEADER = struct.Struct("<2sBBHIQIBBBB")
MAX_PAYLOAD = 65535
FLAG_SUPPLY = 1


def crc16(data: bytes) -> int:
    """CRC-16/CCITT-FALSE."""
    return binascii.crc_hqx(data, 0xFFFF)


@dataclass
class BoardFrame:
    seq: int
    t0_ns: int
    period_ns: int
    adc: npt.NDArray[np.int32]  # (A, S)
    counters: npt.NDArray[np.uint32]  # (C, S)
    supply_v: float = math.nan
    excitation_v: float = math.nan
    #: set by the parser: the sequence number or board time went back (the board restarted before this frame)
    restarted: bool = False

    @property
    def n_samples(self) -> int:
        return int(self.adc.shape[1] if self.adc.size else self.counters.shape[1])


def pack(f: BoardFrame) -> bytes:
    """One frame as the board sends it."""
    a, s = f.adc.shape
    c = f.counters.shape[0]
    supply = math.isfinite(f.supply_v) or math.isfinite(f.excitation_v)
    payload = (
        np.ascontiguousarray(f.adc, dtype="<i4").tobytes()
        + np.ascontiguousarray(f.counters, dtype="<u4").tobytes()
        + struct.pack("<ff", f.supply_v, f.excitation_v)
    )
    head = HEADER.pack(
        SYNC,
        VERSION,
        TYPE_SAMPLES,
        len(payload),
        f.seq & 0xFFFFFFFF,
        f.t0_ns,
        f.period_ns,
        s,
        a,
        c,
        FLAG_SUPPLY if supply else 0,
    )
    body = head + payload
    return body + struct.pack("<H", crc16(body[2:]))


@dataclass
class FrameParser:
    """Frames out of a byte stream. Garbage before a sync is skipped and
    counted; a frame whose header cannot be right, or whose CRC fails, is
    counted and the search goes on one byte later; sequence jumps are counted
    as lost frames."""

    counts: dict[str, int] = field(
        default_factory=lambda: {
            "frames": 0,
            "crc_errors": 0,
            "bad_headers": 0,
            "garbage_bytes": 0,
            "lost_frames": 0,
            "duplicate_frames": 0,
            "restarts": 0,
        }
    )
    last_seq: int | None = None
    last_t0_ns: int | None = None
    _buf: bytearray = field(default_factory=bytearray)

    def feed(self, data: bytes) -> list[BoardFrame]:
        self._buf += data
        out: list[BoardFrame] = []
        buf = self._buf
        pos = 0
        while True:
            i = buf.find(SYNC, pos)
            if i < 0:
                keep = 1 if buf.endswith(SYNC[:1]) else 0
                self.counts["garbage_bytes"] += len(buf) - pos - keep
                pos = len(buf) - keep
                break
            self.counts["garbage_bytes"] += i - pos
            pos = i
            if len(buf) - pos < HEADER.size:
                break
            _s, ver, kind, n, seq, t0, period, s, a, c, _fl = HEADER.unpack_from(buf, pos)
            if ver != VERSION or kind != TYPE_SAMPLES or s == 0 or n != 4 * a * s + 4 * c * s + 8 or period == 0:
                self.counts["bad_headers"] += 1
                pos += 1
                continue
            end = pos + HEADER.size + n + 2
            if len(buf) < end:
                break
            (crc,) = struct.unpack_from("<H", buf, end - 2)
            if crc16(bytes(buf[pos + 2 : end - 2])) != crc:
                self.counts["crc_errors"] += 1
                pos += 1
                continue
            p0 = pos + HEADER.size
            adc = np.frombuffer(buf, dtype="<i4", count=a * s, offset=p0).reshape(a, s).astype(np.int32)
            cnt = np.frombuffer(buf, dtype="<u4", count=c * s, offset=p0 + 4 * a * s).reshape(c, s).astype(np.uint32)
            supply, exc = struct.unpack_from("<ff", buf, p0 + 4 * (a + c) * s)
            pos = end
            if self.last_seq is not None and seq == self.last_seq and t0 == self.last_t0_ns:
                self.counts["duplicate_frames"] += 1  # sent twice: its samples are already out
                continue
            restart = False
            if self.last_seq is not None and seq != (self.last_seq + 1) & 0xFFFFFFFF:
                missed = (seq - self.last_seq - 1) & 0xFFFFFFFF
                if missed < 1 << 31:
                    self.counts["lost_frames"] += missed
                else:  # the sequence went back: the board restarted
                    restart = True
            if self.last_t0_ns is not None and t0 < self.last_t0_ns:
                restart = True  # board time went back
            self.counts["restarts"] += restart
            self.last_seq, self.last_t0_ns = seq, t0
            out.append(BoardFrame(seq, t0, period, adc, cnt, supply, exc, restarted=restart))
            self.counts["frames"] += 1
        del buf[:pos]
        return out
