"""Injectable clocks: the wall clock for live runs, a manual one for tests and replay."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import Protocol


class Clock(Protocol):
    """Monotonic time in ns, and a way to wait for it."""

    def now_ns(self) -> int: ...

    def sleep_until_ns(self, t_ns: int, stop: threading.Event | None = None) -> bool:
        """Wait until ``t_ns``; False when ``stop`` was set first."""
        ...


class WallClock:
    """time.monotonic_ns, with an interruptible sleep."""

    def now_ns(self) -> int:
        return time.monotonic_ns()

    def sleep_until_ns(self, t_ns: int, stop: threading.Event | None = None) -> bool:
        while True:
            left = (t_ns - time.monotonic_ns()) / 1e9
            if left <= 0:
                return True
            if stop is not None:
                if stop.wait(min(left, 0.05)):
                    return False
            else:
                time.sleep(min(left, 0.05))


class ManualClock:
    """A clock that only moves when told to (or when slept on: it jumps)."""

    def __init__(self, t_ns: int = 0) -> None:
        self.t_ns = t_ns

    def now_ns(self) -> int:
        return self.t_ns

    def advance(self, dt_ns: int) -> None:
        self.t_ns += dt_ns

    def sleep_until_ns(self, t_ns: int, stop: threading.Event | None = None) -> bool:
        if stop is not None and stop.is_set():
            return False
        self.t_ns = max(self.t_ns, t_ns)
        return True


#: the process's anchor of monotonic time to UTC, taken once at start: (utc ns, monotonic ns)
_ANCHOR = (time.time_ns(), time.monotonic_ns())
STEP_NS = 500_000_000  #: a system clock this far from the anchored time has been stepped (NTP slews less)


class UtcClock:
    """UTC in ns since the Unix epoch, for a recording's receipt times: the
    monotonic clock anchored to the system's UTC once, at the process's start
    (or at ``anchor``). A step of the system clock (an NTP correction, a GNSS
    time fix on a tractor without a real-time clock) leaves these times
    steady, so file splitting, durations and pass times do not jump;
    :meth:`clock_step_ns` tells that one happened and by how much.
    ``monotonic_ns`` and ``utc_ns`` are injectable for tests."""

    def __init__(
        self,
        monotonic_ns: Callable[[], int] = time.monotonic_ns,
        utc_ns: Callable[[], int] = time.time_ns,
        anchor: tuple[int, int] | None = None,
    ) -> None:
        self._mono, self._utc = monotonic_ns, utc_ns
        if anchor is None:
            anchor = _ANCHOR if monotonic_ns is time.monotonic_ns else (utc_ns(), monotonic_ns())
        self._utc0, self._mono0 = anchor
        self._reported_ns = utc_ns() - self.now_ns()  # what the system clock was already off by

    def now_ns(self) -> int:
        return self._utc0 + (self._mono() - self._mono0)

    def sleep_until_ns(self, t_ns: int, stop: threading.Event | None = None) -> bool:
        return WallClock().sleep_until_ns(time.monotonic_ns() + (t_ns - self.now_ns()), stop)

    def clock_step_ns(self) -> int:
        """How far the system clock has stepped since the last call (ns,
        positive forwards), or 0 when it moved by less than ``STEP_NS``."""
        off = self._utc() - self.now_ns()
        step = off - self._reported_ns
        if abs(step) < STEP_NS:
            return 0
        self._reported_ns = off
        return step


class FollowClock:
    """``origin_ns`` plus another time source's current ns (the simulator's
    time, as it advances): a recording of simulated work in simulated time."""

    def __init__(self, origin_ns: int, source_ns: Callable[[], int]) -> None:
        self.origin_ns = origin_ns
        self.source_ns = source_ns

    def now_ns(self) -> int:
        return self.origin_ns + self.source_ns()

    def sleep_until_ns(self, t_ns: int, stop: threading.Event | None = None) -> bool:
        while self.now_ns() < t_ns:
            if stop is not None and stop.wait(0.001):
                return False
            if stop is None:
                time.sleep(0.001)
        return True


class ScaledClock:
    """``origin_ns`` plus ``speed`` times the monotonic time since
    ``mono0_ns``: simulated time run ``speed`` times faster than the wall
    clock, the same in every process that is given the same ``mono0_ns``
    (CLOCK_MONOTONIC is the machine's, not the process's). The recorder of
    ``tlog record --processes`` on the simulated tractor."""

    def __init__(self, origin_ns: int, speed: float, mono0_ns: int | None = None) -> None:
        if speed <= 0:
            raise ValueError("a scaled clock needs a speed above 0")
        self.origin_ns = origin_ns
        self.speed = speed
        self.mono0_ns = time.monotonic_ns() if mono0_ns is None else mono0_ns

    def now_ns(self) -> int:
        return self.origin_ns + int((time.monotonic_ns() - self.mono0_ns) * self.speed)

    def sleep_until_ns(self, t_ns: int, stop: threading.Event | None = None) -> bool:
        wall = self.mono0_ns + int((t_ns - self.origin_ns) / self.speed)
        return WallClock().sleep_until_ns(wall, stop)
