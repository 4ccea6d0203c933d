"""A capture's times onto a recording's clock, for the capture imports
(``tlog can import``, ``tlog gnss import``), streamed: nothing is held.

A recording's times are unsigned nanoseconds, so a capture's own times are
shifted by one offset chosen at its first frame: with ``start_ns`` (``--start``,
a UTC time) the first frame is placed there; without it, times are kept as
they are, unless the first is negative (an oscilloscope export relative to
its trigger puts the samples before the trigger at negative times), when
they are shifted so that the first frame is at 0. A frame still before 0
after the shift (earlier than a negative first frame) is placed at 0. Times
that go backwards or repeat are kept, in file order, and counted:
:meth:`Timeline.notes` says what was done, in a line each.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from datetime import UTC, datetime, timedelta

#: times before this (2001-09-09 UTC) are taken as relative to the capture's start, not UTC
UTC_FROM_NS = 1_000_000_000 * 1_000_000_000


def iso(t_ns: int) -> str:
    s, ns = divmod(t_ns, 1_000_000_000)
    return time.strftime("%Y-%m-%dT%H:%M:%S", time.gmtime(s)) + f".{ns // 1_000_000:03d}Z"


def parse_utc(text: str) -> int:
    """``2026-06-01T06:00:00Z`` (fractions and a ``+00:00`` offset allowed) -> ns since the epoch."""
    t = datetime.fromisoformat(text.strip().replace("Z", "+00:00"))
    if t.tzinfo is None:
        t = t.replace(tzinfo=UTC)
    return (t - datetime(1970, 1, 1, tzinfo=UTC)) // timedelta(microseconds=1) * 1000


@dataclass
class Timeline:
    """Places each frame's time (see the module docstring)."""

    start_ns: int | None = None
    offset_ns: int | None = None
    first_ns: int | None = None
    frames: int = 0
    negative: int = 0
    clamped: int = 0
    backwards: int = 0
    max_back_ns: int = 0
    duplicates: int = 0
    #: frames without a time of their own (placed by the importer after the one before)
    undated: int = 0
    _prev: int | None = None

    def place(self, t_ns: int) -> int:
        """The recording time (ns, >= 0) of a frame at capture time ``t_ns``."""
        if self.offset_ns is None:
            self.first_ns = t_ns
            if self.start_ns is not None:
                self.offset_ns = self.start_ns - t_ns
            else:
                self.offset_ns = -t_ns if t_ns < 0 else 0
        self.frames += 1
        if t_ns < 0:
            self.negative += 1
        prev = self._prev
        if prev is not None:
            if t_ns < prev:
                self.backwards += 1
                self.max_back_ns = max(self.max_back_ns, prev - t_ns)
            elif t_ns == prev:
                self.duplicates += 1
        self._prev = t_ns
        t = t_ns + self.offset_ns
        if t < 0:
            self.clamped += 1
            return 0
        return t

    def notes(self, what: str = "frames") -> list[str]:
        """What was done to the times, a line each (none when nothing was)."""
        out: list[str] = []
        if self.first_ns is None or self.offset_ns is None:
            return out
        first, off = self.first_ns, self.offset_ns
        if self.start_ns is not None:
            out.append(f"times anchored: the first of the {what} (at {first / 1e9:.6f} s) placed at "
                       f"{iso(self.start_ns)} (--start), every time shifted by {off / 1e9:+.6f} s")
        elif off:
            out.append(f"{self.negative} {what} had negative times (before the trigger): every time shifted by "
                       f"{off / 1e9:+.6f} s so that the first (at {first / 1e9:.6f} s) is at 0; "
                       "--start UTC anchors them instead")
        elif first < UTC_FROM_NS:
            out.append(f"times are relative to the capture's start (the first at {first / 1e9:.6f} s): "
                       "kept as they are (from 1970-01-01 in a recording); --start UTC anchors them")
        if self.clamped:
            out.append(f"{self.clamped} {what} earlier than the first, before 0 after the shift: placed at 0")
        if self.backwards:
            out.append(f"{self.backwards} {what} earlier than the one before them (by up to "
                       f"{self.max_back_ns / 1e6:.3f} ms): kept in file order with their own times")
        if self.duplicates:
            out.append(f"{self.duplicates} {what} at the same time as the one before them: kept")
        if self.undated:
            out.append(f"{self.undated} {what} without a UTC date and time: placed 100 ms after the one before")
        return out
