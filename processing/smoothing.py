"""Moving-average smoothing with a value every ``step`` samples (10 ms at 1 kHz)."""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from processing._num import FloatArray


class MovingAverage:
    """Streaming moving average over ``window`` samples, emitting every ``step``.

    ``push`` returns the new mean when one is due, otherwise None. NaN samples
    are skipped (they never enter the mean)."""

    def __init__(self, window: int, step: int) -> None:
        if window < 1 or step < 1:
            raise ValueError("window and step must be at least 1")
        self.window = window
        self.step = step
        self._buf: deque[float] = deque(maxlen=window)
        self._n = 0
        self.value = math.nan

    def push(self, x: float) -> float | None:
        """Add one sample; the mean when a value is due."""
        if x == x:  # not NaN
            self._buf.append(x)
        self._n += 1
        if self._n % self.step:
            return None
        self.value = math.fsum(self._buf) / len(self._buf) if self._buf else math.nan
        return self.value

    def reset(self) -> None:
        self._buf.clear()
        self._n = 0
        self.value = math.nan


def moving_average_decimated(x: FloatArray, window: int, step: int) -> FloatArray:
    """The same as :class:`MovingAverage` over an array without NaN: the mean of
    the last ``window`` samples at every ``step``-th sample."""
    x = np.asarray(x, dtype=np.float64)
    c = np.concatenate(([0.0], np.cumsum(x)))
    ends = np.arange(step, x.size + 1, step)
    starts = np.maximum(ends - window, 0)
    return (c[ends] - c[starts]) / (ends - starts)


def samples_for_ms(ms: float, rate_hz: float) -> int:
    """Whole samples in a span of milliseconds at a rate (at least 1)."""
    return max(1, round(ms * rate_hz / 1000.0))
