"""Smoothing and streaming statistics."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from processing.controller.window import _Window
from processing.smoothing import samples_for_ms
from processing.stats import RunningStats


@given(
    x=st.lists(st.one_of(st.floats(-1e3, 1e3), st.just(math.nan)), min_size=1, max_size=300),
    cuts=st.lists(st.integers(1, 40), min_size=1, max_size=30),
    step=st.integers(1, 12),
    steps=st.integers(1, 12),
)
def test_the_controllers_window_is_the_mean_of_the_finite_samples_of_its_last_steps(
    x: list[float], cuts: list[int], step: int, steps: int
) -> None:
    """The smoothing the controller runs (a value at the end of every ``step``
    samples, over the last ``steps`` steps), fed in blocks of any length."""
    a = np.array(x)
    w = _Window(steps)
    got: list[float] = []
    i = 0
    k = 0
    while i < a.size:
        n = cuts[k % len(cuts)]
        k += 1
        blk = a[i : i + n]
        first = (-i - 1) % step
        got += w.push(blk, np.arange(first, blk.size, step))
        i += blk.size
    ends = np.arange(step - 1, a.size, step)
    want = []
    for e in ends:
        seg = a[max(0, e + 1 - steps * step) : e + 1]
        fin = seg[np.isfinite(seg)]
        want.append(float(fin.mean()) if fin.size else math.nan)
    assert len(got) == len(want)
    np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-9)


def test_samples_for_ms() -> None:
    assert samples_for_ms(100, 1000) == 100 and samples_for_ms(10, 1000) == 10 and samples_for_ms(0.1, 1000) == 1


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
