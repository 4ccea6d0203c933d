"""storage.mcap_scan.read_range: a time range of a few channels through a finished file's chunk index."""

from __future__ import annotations

from pathlib import Path

import pytest
from mcap.reader import make_reader

import schemas
from schemas import pb
from storage.mcap_io import McapWriter
from storage.mcap_scan import NotMcapError, read_range


def _write(p: Path, n: int = 3000, close: bool = True) -> McapWriter:
    w = McapWriter(p, chunk_size=4096, fsync=False, schema_for=schemas.schema_for)
    for i in range(n):
        t = 1_000_000 + i * 1000
        v = pb.ValveCommand(seq=i, t_ns=t, command_v=4.0)
        d = pb.DerivedState(seq=i, t_ns=t, fx_kn=float(i))
        w.write("tlog/t/control/valve", "tlog.v1.ValveCommand", schemas.encode(v), t, t, i)
        w.write("tlog/t/derived/state", "tlog.v1.DerivedState", schemas.encode(d), t + 1, t, i)
    if close:
        w.close()
    return w


def test_a_range_is_what_the_mcap_reader_gives_for_it(tmp_path: Path) -> None:
    p = tmp_path / "a.mcap"
    _write(p)
    t0, t1 = 1_000_000 + 700 * 1000, 1_000_000 + 1900 * 1000
    got = read_range(p, lambda ch: ch.topic == "tlog/t/derived/state", t0, t1)
    assert got is not None
    with open(p, "rb") as fh:
        r = make_reader(fh)
        summary = r.get_summary()
        assert summary is not None and len(summary.chunk_indexes) > 20  # many chunks, most outside the range
        ref = [(m.log_time, m.data) for _s, c, m in r.iter_messages(topics=["tlog/t/derived/state"])
               if t0 <= m.log_time <= t1]  # fmt: skip
    assert [(m[2], m[4]) for m in got] == ref
    assert [schemas.decode(pb.DerivedState, m[4]).fx_kn for m in got] == [float(i) for i in range(700, 1900)]


def test_an_unfinished_file_has_no_index_to_read_through(tmp_path: Path) -> None:
    p = tmp_path / "open.mcap"
    w = _write(p, 500, close=False)
    w.flush()
    try:
        assert read_range(p, lambda ch: True, 0, 2**62) is None
    finally:
        w.close()


def test_a_damaged_chunk_in_the_range_is_an_error_saying_where(tmp_path: Path) -> None:
    p = tmp_path / "bad.mcap"
    _write(p)
    with open(p, "rb") as fh:
        s = make_reader(fh).get_summary()
        assert s is not None
        ci = s.chunk_indexes[5]
    raw = bytearray(p.read_bytes())
    mid = ci.chunk_start_offset + ci.chunk_length // 2
    raw[mid : mid + 16] = b"\xff" * 16
    p.write_bytes(bytes(raw))
    with pytest.raises(NotMcapError, match=f"chunk at byte {ci.chunk_start_offset}"):
        read_range(p, lambda ch: True, ci.message_start_time, ci.message_end_time)
