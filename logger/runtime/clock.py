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


class UtcClock:
    """Wall-clock UTC, ns since the Unix epoch: a recording's receipt times."""

    def now_ns(self) -> int:
        return time.time_ns()

    def sleep_until_ns(self, t_ns: int, stop: threading.Event | None = None) -> bool:
        return WallClock().sleep_until_ns(time.monotonic_ns() + (t_ns - time.time_ns()), stop)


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
