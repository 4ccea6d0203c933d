"""Streaming statistics for pass summaries: count, mean, standard deviation
(Welford's update, Chan's merge), min and max. NaN values are not counted."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from processing._num import Num


@dataclass
class RunningStats:
    """Count, mean, sum of squared deviations, min and max of a stream."""

    count: int = 0
    mean: float = math.nan
    m2: float = 0.0
    min: float = math.nan
    max: float = math.nan

    def update(self, x: Num) -> RunningStats:
        """Add a value or an array of values (NaN skipped); returns self."""
        if isinstance(x, (float, int, np.floating, np.integer)):
            v = float(x)
            if v != v:
                return self
            n = self.count + 1
            if self.count == 0:
                self.count, self.mean, self.m2, self.min, self.max = 1, v, 0.0, v, v
                return self
            d = v - self.mean
            self.mean += d / n
            self.m2 += d * (v - self.mean)
            self.count = n
            self.min = min(self.min, v)
            self.max = max(self.max, v)
            return self
        a = np.asarray(x, dtype=np.float64).ravel()
        a = a[~np.isnan(a)]
        if a.size == 0:
            return self
        m = float(a.mean())
        other = RunningStats(int(a.size), m, float(((a - m) ** 2).sum()), float(a.min()), float(a.max()))
        return self.merge(other)

    def merge(self, other: RunningStats) -> RunningStats:
        """Fold another partial result into this one; returns self."""
        if other.count == 0:
            return self
        if self.count == 0:
            self.count, self.mean, self.m2, self.min, self.max = other.count, other.mean, other.m2, other.min, other.max
            return self
        n = self.count + other.count
        d = other.mean - self.mean
        self.mean += d * other.count / n
        self.m2 += other.m2 + d * d * self.count * other.count / n
        self.count = n
        self.min = min(self.min, other.min)
        self.max = max(self.max, other.max)
        return self

    @property
    def variance(self) -> float:
        """Sample variance (n - 1); NaN below two values."""
        return self.m2 / (self.count - 1) if self.count > 1 else math.nan

    @property
    def std(self) -> float:
        """Sample standard deviation (n - 1); NaN below two values."""
        v = self.variance
        return math.sqrt(v) if v == v else math.nan

    def copy(self) -> RunningStats:
        return RunningStats(self.count, self.mean, self.m2, self.min, self.max)
