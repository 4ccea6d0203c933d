"""The tractor's rate of climb (mm/s) from GNSS altitude, for the depth
estimator's lag term (:mod:`processing.controller.estimator`): a tine deep in
the soil follows the body's rise and fall late, so that climbing a slope it
works deeper than IID says.

The least-squares slope of the altitude against time over the last
``window_s`` of RTK-fixed fixes in work (quality 4: a few cm vertically; a
float fix's decimetres make a slope over seconds meaningless, and it is left
out); the controller resets it out of work, so that a headland's turn never
enters a pass's climb. NaN with fewer than ``min_fixes`` of them. Plain
floats, the fixes in the order they came (``tlog verify`` feeds them in the
same order).

Why 20 s: on the tuning seeds (101-103) the lag learnt beside the depth wheel
from a 2 s slope was 0.21 s, from 4 s 0.59 s (seed 101) or none (102, 103),
from 10 s 0.73 s and from 20 s 0.90 s (seed 102), against 0.87 s from the
long climbs of seed 3 with 4 s: the antenna's quicker rise and fall (its
pitch over the field's shorter undulations) is not what the tine follows
late; the slope's sustained climb is.
"""

from __future__ import annotations

import math
from collections import deque

#: NMEA GGA quality of an RTK-fixed position
RTK_FIXED = 4


class ClimbRate:
    """Push each fix; ``rate_mm_s`` is the climb over the last ``window_s``
    (worked out once per fix: the control step only reads it)."""

    def __init__(self, window_s: float = 20.0, min_fixes: int = 50, stale_s: float = 1.0) -> None:
        self.window_ns = int(window_s * 1e9)
        self.stale_ns = int(stale_s * 1e9)
        self.min_fixes = min_fixes
        self._fixes: deque[tuple[int, float]] = deque()
        self._rate = math.nan
        self._t_ns: int | None = None

    def push(self, t_ns: int, alt_m: float, quality: int, flags: int = 0, now_ns: int | None = None) -> None:
        """One fix at sample time ``t_ns`` (the receiver's clock: the slope's time): its altitude (m), GGA
        quality and validity flags; ``now_ns`` the control step's time it arrived at (the clock
        ``rate_mm_s`` is asked in; ``t_ns`` where both are one clock)."""
        if quality == RTK_FIXED and not flags and math.isfinite(alt_m):
            self._fixes.append((t_ns, alt_m))
        while self._fixes and self._fixes[0][0] < t_ns - self.window_ns:
            self._fixes.popleft()
        # staleness in the control step's clock: on a retrofit the pots are stamped by the board's clock and
        # the fixes in UTC, so comparing a step's time with a fix's would never find the fixes stale
        self._t_ns = t_ns if now_ns is None else now_ns
        self._rate = self._slope()

    def reset(self) -> None:
        """Forget the fixes (out of work)."""
        if self._fixes:
            self._fixes.clear()
        self._rate = math.nan

    def rate_mm_s(self, t_ns: int) -> float:
        """The climb (mm/s) as of the latest fix; NaN with too few fixes, or none for ``stale_s`` (``t_ns`` in
        the clock ``push`` was given as ``now_ns``)."""
        if self._t_ns is None or t_ns - self._t_ns > self.stale_ns:
            return math.nan
        return self._rate

    def _slope(self) -> float:
        fx = self._fixes
        n = len(fx)
        if n < self.min_fixes:
            return math.nan
        t0 = fx[0][0]
        ts = [(t - t0) * 1e-9 for t, _ in fx]
        tm = sum(ts) / n
        am = sum(a for _, a in fx) / n
        sxx = sum((t - tm) ** 2 for t in ts)
        if sxx <= 0.0:
            return math.nan
        sxy = sum((t - tm) * (a - am) for t, (_, a) in zip(ts, fx, strict=True))
        return 1000.0 * sxy / sxx
