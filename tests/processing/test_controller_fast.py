"""The controller's fast paths give what the plain ones give: the smoothing
window worked in numpy over a run of steps, bit for bit against its loop;
the advice worked out once a second of sample time within a pass."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from processing.controller.window import _VECTOR_PIECES, _Window

_finite = st.floats(-1e6, 1e6, allow_nan=False, allow_infinity=False, allow_subnormal=False)


def _loop(w: _Window, sums: list[float], counts: list[int]) -> list[float]:
    """The window's own loop, one step at a time (the live node's way)."""
    out: list[float] = []
    for s, c in zip(sums, counts, strict=True):
        out += w.push_pieces([s], [c], [True])
    return out


@settings(max_examples=200, deadline=None)
@given(
    steps=st.integers(1, 40),
    before=st.lists(st.tuples(_finite, st.integers(0, 10)), max_size=60),
    run=st.lists(st.tuples(_finite, st.integers(0, 10)), min_size=_VECTOR_PIECES, max_size=120),
)
def test_the_window_over_a_run_of_steps_is_its_loop_bit_for_bit(
    steps: int, before: list[tuple[float, int]], run: list[tuple[float, int]]
) -> None:
    a, b = _Window(steps), _Window(steps)
    for s, c in before:  # the same history in both (a window part full, full, or empty)
        a.push_pieces([s], [c], [True])
        b.push_pieces([s], [c], [True])
    sums, counts = [s for s, _ in run], [c for _, c in run]
    want = _loop(a, sums, counts)
    got = b.push_pieces(sums, counts, [True] * len(run))  # the numpy path
    assert [repr(x) for x in got] == [repr(x) for x in want]  # repr: exact floats, nan as nan
    assert (b._sum, b._count, list(b._parts)) == (a._sum, a._count, list(a._parts))
    # and they go on alike
    assert repr(b.push_pieces([1.5], [3], [True])) == repr(a.push_pieces([1.5], [3], [True]))


def test_a_run_with_a_step_split_across_blocks_takes_the_loop() -> None:
    """Pieces that do not each end a step (blocks not on step boundaries) keep the loop's carry."""
    a, b = _Window(3), _Window(3)
    sums = [float(k) for k in range(40)]
    ends = [k % 2 == 1 for k in range(40)]
    got = a.push_pieces(sums, [1] * 40, ends)
    want: list[float] = []
    for s, e in zip(sums, ends, strict=True):
        want += b.push_pieces([s], [1], [e])
    assert got == want and len(got) == 20
    assert math.isclose(got[-1], sum(range(34, 40)) / 6)


def test_the_advice_is_worked_out_again_once_a_second_and_at_each_pass(preset) -> None:  # type: ignore[no-untyped-def]
    from processing.controller import ControllerCore
    from processing.controller.core import ADVICE_EVERY_NS
    from processing.stats import RunningStats

    core = ControllerCore(preset)
    core.lowered, core.pass_id = True, 1

    def stats(dbp_kw: float) -> None:
        vals = {"dbp_kw": dbp_kw, "fx_kn": 30.0, "fy_kn": 5.0, "speed_m_s": 1.2, "slip_rear": 0.1}
        core._pass_stats = {k: RunningStats().update(np.full(60, v)) for k, v in vals.items()}

    stats(36.0)
    first = core._advice(0)
    assert first and "kW of wheel power unused" in first[0]
    stats(90.0)  # the pass's means move a long way
    assert core._advice(ADVICE_EVERY_NS - 1) == first  # within the second: the same lines
    later = core._advice(ADVICE_EVERY_NS)
    assert later != first  # a second on: worked out from the means now
    stats(36.0)
    core.pass_id = 2  # a new pass does not wait for the second
    assert core._advice(ADVICE_EVERY_NS + 1) == first
    core.lowered = False
    assert core._advice(ADVICE_EVERY_NS + 2) == []  # out of work: none
