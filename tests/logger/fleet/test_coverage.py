"""What the office decides it holds live: interval sets of sequence numbers, and a file's manifest against them."""

from __future__ import annotations

from hypothesis import given, settings
from hypothesis import strategies as st

from logger.fleet.office import Intervals, SessionCoverage


@settings(max_examples=60, deadline=None)
@given(st.lists(st.integers(0, 300), max_size=200))
def test_intervals_hold_exactly_the_numbers_added(xs: list[int]) -> None:
    iv = Intervals()
    for x in xs:
        iv.add(x)
    have = set(xs)
    spans = iv.spans()
    assert all(a <= b for a, b in spans) and all(spans[i][1] + 1 < spans[i + 1][0] for i in range(len(spans) - 1))
    assert {n for a, b in spans for n in range(a, b + 1)} == have
    for a in range(0, 300, 7):
        for b in (a, a + 3, a + 40):
            assert iv.covers(a, b) == all(n in have for n in range(a, b + 1))
    assert Intervals(spans).spans() == spans


def test_a_file_is_held_live_only_if_every_message_of_it_came() -> None:
    cov = SessionCoverage()
    cov.merge({"seqs": {"tlog/t1/pots/data": [[0, 99], [130, 400]]}, "counts": {"tlog/t1/control/request": 2}})
    whole = {"tlog/t1/pots/data": {"n": 100, "first": 0, "last": 99}, "tlog/t1/control/request": {"n": 2}}
    assert cov.holds(whole, {"tlog/t1/control/request": 2}) == (True, "")
    cut = {"tlog/t1/pots/data": {"n": 101, "first": 100, "last": 200}}
    ok, why = cov.holds(cut, {})
    assert not ok and "100..200 not all received live" in why
    more_requests = {"tlog/t1/control/request": {"n": 1}}
    assert not cov.holds(more_requests, {"tlog/t1/control/request": 3})[0]  # the session held 3 by then
    assert not cov.holds({"tlog/t1/gnss/data": {"n": 1, "first": 0, "last": 0}}, {})[0]  # a key never heard
