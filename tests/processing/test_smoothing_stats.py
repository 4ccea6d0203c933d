"""Smoothing and streaming statistics."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from processing.smoothing import MovingAverage, moving_average_decimated, samples_for_ms
from processing.stats import RunningStats


def test_moving_average_every_10_ms() -> None:
    ma = MovingAverage(window=samples_for_ms(100, 1000), step=samples_for_ms(10, 1000))
    x = np.arange(1000, dtype=float)
    out = [v for v in (ma.push(float(v)) for v in x) if v is not None]
    assert len(out) == 100
    assert np.allclose(out, moving_average_decimated(x, 100, 10))
    assert out[-1] == pytest.approx(x[-100:].mean())


def test_moving_average_skips_nan() -> None:
    ma = MovingAverage(4, 2)
    ma.push(1.0)
    assert ma.push(math.nan) == 1.0


values = st.lists(st.floats(min_value=-1e6, max_value=1e6), min_size=0, max_size=200)


@given(a=values, b=values)
def test_stats_merge_equals_one_pass(a: list[float], b: list[float]) -> None:
    one = RunningStats()
    for v in a + b:
        one.update(v)
    merged = RunningStats().update(np.array(a)).merge(RunningStats().update(np.array(b)))
    both = np.array(a + b)
    assert one.count == merged.count == both.size
    if both.size:
        assert one.mean == pytest.approx(both.mean(), rel=1e-9, abs=1e-6)
        assert merged.mean == pytest.approx(both.mean(), rel=1e-9, abs=1e-6)
        assert merged.min == both.min() and merged.max == both.max()
    if both.size > 1:
        assert merged.std == pytest.approx(both.std(ddof=1), rel=1e-6, abs=1e-6)
        assert one.std == pytest.approx(both.std(ddof=1), rel=1e-6, abs=1e-6)


def test_stats_are_stable_far_from_zero() -> None:
    x = 1e9 + np.array([4.0, 7.0, 13.0, 16.0])
    s = RunningStats()
    for v in x:
        s.update(float(v))
    assert s.variance == pytest.approx(30.0)


def test_stats_skip_nan() -> None:
    s = RunningStats().update(np.array([1.0, np.nan, 3.0]))
    assert s.count == 2 and s.mean == 2.0
