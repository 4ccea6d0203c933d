"""The board frame protocol: round trip, resynchronisation, CRC and lost frames, fuzzing."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from processing.board import HEADER, BoardFrame, FrameParser, crc16, pack


def _frame(seq: int, a: int = 9, c: int = 6, s: int = 10) -> BoardFrame:
    rng = np.random.default_rng(seq)
    return BoardFrame(
        seq,
        10_000_000 * seq,
        1_000_000,
        rng.integers(0, 65535, (a, s)).astype(np.int32),
        rng.integers(0, 2**32, (c, s), dtype=np.uint64).astype(np.uint32),
        10.0,
        9.5,
    )


def test_crc_is_ccitt_false() -> None:
    assert crc16(b"123456789") == 0x29B1  # the CRC-16/CCITT-FALSE check value


def test_round_trip_in_pieces() -> None:
    frames = [_frame(i) for i in range(20)]
    data = b"".join(pack(f) for f in frames)
    assert len(pack(frames[0])) == HEADER.size + 4 * 9 * 10 + 4 * 6 * 10 + 8 + 2
    p = FrameParser()
    got = []
    for i in range(0, len(data), 37):
        got += p.feed(data[i : i + 37])
    assert [g.seq for g in got] == list(range(20))
    for g, f in zip(got, frames, strict=True):
        assert np.array_equal(g.adc, f.adc) and np.array_equal(g.counters, f.counters)
    assert got[3].supply_v == 10.0 and got[3].excitation_v == 9.5 and got[3].t0_ns == 30_000_000
    assert p.counts == {
        "frames": 20,
        "crc_errors": 0,
        "bad_headers": 0,
        "garbage_bytes": 0,
        "lost_frames": 0,
        "duplicate_frames": 0,
        "restarts": 0,
    }


def test_garbage_corruption_and_loss_are_counted_and_the_rest_kept() -> None:
    good = [pack(_frame(i)) for i in range(10)]
    bad = bytearray(good[4])
    bad[100] ^= 0x55  # one flipped byte: CRC fails
    stream = b"\x00\xa5junk" + good[0] + good[1] + b"\xa5\x5a\x07" + good[2] + good[3] + bytes(bad) + good[5] + good[7]
    p = FrameParser()
    got = p.feed(stream)
    assert [g.seq for g in got] == [0, 1, 2, 3, 5, 7]
    assert p.counts["crc_errors"] == 1
    assert p.counts["lost_frames"] == 2  # 4 (corrupted) and 6 (never sent)
    assert p.counts["garbage_bytes"] > 0 and p.counts["bad_headers"] >= 1


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=3000), st.integers(0, 2000), st.integers(1, 400))
def test_fuzzed_streams_never_raise(junk: bytes, cut: int, piece: int) -> None:
    good = pack(_frame(1)) + pack(_frame(2))
    stream = junk[: len(junk) // 2] + good[:cut] + junk[len(junk) // 2 :] + good
    p = FrameParser()
    got = []
    for i in range(0, len(stream), piece):
        got += p.feed(stream[i : i + piece])
    assert [g.seq for g in got][-2:] == [1, 2] or [g.seq for g in got][-1:] == [2]
    assert p.counts["frames"] == len(got)
