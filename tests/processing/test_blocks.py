"""The chain calibrator: pulse rates over the window, validity flags, what a block says of its flags."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from processing.blocks import ChainCalibrator


def _rate_alone(hist: np.ndarray | None, c: np.ndarray, w: int, gap: bool) -> tuple[np.ndarray, np.ndarray]:
    """One counter's pulses per sample over the last ``w`` samples, and its history (the reference)."""
    if hist is None or gap:
        hist = np.full(1, c[0] if c.size else 0, dtype=np.int64)
    h = np.concatenate((hist, c))
    idx = np.arange(hist.size, h.size)
    back = np.maximum(idx - w, 0)
    span = (idx - back).astype(np.float64)
    with np.errstate(invalid="ignore", divide="ignore"):
        rate = np.where(span > 0, (h[idx] - h[back]).astype(np.float64) / span, 0.0)
    return rate, h[-w:]


@settings(deadline=None, max_examples=40)
@given(
    steps=st.lists(
        st.tuples(st.integers(1, 30), st.booleans(), st.lists(st.integers(0, 5), min_size=5, max_size=5)),
        min_size=1,
        max_size=30,
    )
)
def test_every_pulse_channel_at_once_is_each_channel_alone(preset, steps) -> None:  # type: ignore[no-untyped-def]
    """The encoders' five counters are rated together; each equals its own
    window rate, across gaps (the rate starts afresh) and blocks of any size."""
    cal = ChainCalibrator(preset, "encoders")
    names = ["FOS", "FNS", "ROS", "RNS", "SOG"]
    per = cal.cc.period_ns
    totals = np.zeros(5, dtype=np.int64)
    hists: dict[str, np.ndarray | None] = dict.fromkeys(names)
    t0 = 0
    for n, gap, incs in steps:
        if gap:
            t0 += 5 * per  # samples missing before this block
        counts = {}
        for k, ch in enumerate(names):
            counts[ch] = totals[k] + np.cumsum(np.full(n, incs[k], dtype=np.int64))
            totals[k] = counts[ch][-1]
        b = cal.calibrate(t0, counts)
        really_gap = gap and t0 > 0
        for ch in names:
            rate, hists[ch] = _rate_alone(hists[ch], counts[ch], cal._window, really_gap)
            want = cal.config.cal(ch).to_eng(rate, dt_s=per / 1e9)  # type: ignore[call-arg]
            assert np.array_equal(b.channels[ch].value, want), (ch, n, gap)
        t0 += n * per


def test_a_block_says_whether_any_sample_is_flagged(preset) -> None:  # type: ignore[no-untyped-def]
    from processing.blocks import volts_to_codes

    cal = ChainCalibrator(preset, "pots")
    eng = {"ELP": 12.0, "FAH": 935.0, "RAH": 700.0, "AID": 380.0}
    code = {ch: int(volts_to_codes(np.array([preset.cal(ch).to_raw(v)]), cal.cc)[0]) for ch, v in eng.items()}
    rng = np.random.default_rng(1)
    ok = cal.calibrate(0, {ch: c + rng.integers(-3, 4, 10) for ch, c in code.items()})
    assert ok.flagged is False and not any(c.flags.any() for c in ok.channels.values())
    noisy = {ch: c + rng.integers(-3, 4, 10) for ch, c in code.items()}
    bad = cal.calibrate(10_000_000, {**noisy, "FAH": np.zeros(10)})
    assert bad.flagged is True and bad.channels["FAH"].flags.all()
