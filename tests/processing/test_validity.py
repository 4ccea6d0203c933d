"""Validity checks flag, and never hide, bad samples."""

from __future__ import annotations

import numpy as np

from processing import validity as v
from processing.validity import ChannelCheck


def test_each_check_sets_its_bit() -> None:
    c = ChannelCheck(valid_min=-10, valid_max=10, raw_min=1.25, raw_max=8.0, max_rate_per_s=1000, stuck_samples=3)
    raw = np.array([5.0, 5.1, 9.0, 5.2, 5.2, 5.2, 5.2, 5.3])
    val = np.array([0.0, 1.0, 2.0, 50.0, 3.0, np.nan, 3.0, 3.0])
    f = c.check(raw, val, dt_s=0.001)
    assert f[0] == 0
    assert f[2] & v.ELECTRICAL
    assert f[3] & v.OUT_OF_RANGE and f[3] & v.RATE
    assert f[5] & v.NOT_FINITE
    assert f[6] & v.STUCK and not f[5] & v.STUCK
    assert v.flag_names(int(f[3])) == ["out_of_range", "rate"]


def test_stuck_run_continues_across_blocks() -> None:
    c = ChannelCheck(valid_min=-10, valid_max=10, stuck_samples=4)
    assert not c.check(np.full(3, 2.0), np.full(3, 2.0), 0.001).any()
    assert c.check(np.full(2, 2.0), np.full(2, 2.0), 0.001)[-1] & v.STUCK


def _slow(c: ChannelCheck) -> ChannelCheck:
    c._all_good = lambda *a: False  # type: ignore[method-assign]
    return c


from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402


@settings(max_examples=200, deadline=None)
@given(
    blocks=st.lists(
        st.lists(st.sampled_from([1.0, 1.0, 1.0, 2.0, 2.5, 9.0, float("nan")]), min_size=1, max_size=60),
        min_size=1,
        max_size=6,
    ),
    stuck=st.integers(0, 6),
)
def test_fast_path_equals_full_check(blocks: list[list[float]], stuck: int) -> None:
    kw = dict(valid_min=0.0, valid_max=5.0, raw_min=0.5, raw_max=8.0, max_rate_per_s=1500.0, stuck_samples=stuck)
    fast, full = ChannelCheck(**kw), _slow(ChannelCheck(**kw))  # type: ignore[arg-type]
    for b in blocks:
        a = np.array(b)
        assert np.array_equal(fast.check(a, a, 0.001), full.check(a, a, 0.001))
        assert fast.same_count == full.same_count or not stuck
