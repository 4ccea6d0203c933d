"""The MCAP writer always finishes its file."""

from __future__ import annotations

from pathlib import Path

import pytest
from mcap.reader import make_reader

import schemas
from schemas import pb
from storage.mcap_io import McapWriter, read_attachment, read_decoded, read_messages


def test_write_read_attach(tmp_path: Path) -> None:
    p = tmp_path / "a.mcap"
    with McapWriter(p, schema_for=schemas.schema_for) as w:
        for i in range(5):
            e = pb.Event(t_ns=i, seq=i, kind=pb.MODE_CHANGED, work_mode="fuel")
            w.write("tlog/t/event/mode", "tlog.v1.Event", schemas.encode(e), 100 + i, i)
        w.attach("tlog-config.toml", "application/toml", b"[tractor]\n", 1)
        w.metadata("tlog", {"tractor": "t"})
    msgs = list(read_messages(p))
    assert [m.publish_time_ns for m in msgs] == list(range(5))
    assert [m.log_time_ns for m in msgs] == [100, 101, 102, 103, 104]
    decoded = list(read_decoded(p))
    assert decoded[2][2].work_mode == "fuel"
    assert read_attachment(p, "tlog-config.toml") == b"[tractor]\n"


def test_file_is_finished_when_the_body_raises(tmp_path: Path) -> None:
    p = tmp_path / "b.mcap"
    with pytest.raises(RuntimeError), McapWriter(p, schema_for=schemas.schema_for) as w:
        w.write("k", "tlog.v1.Event", schemas.encode(pb.Event(seq=1)), 1, 1)
        raise RuntimeError("boom")
    with open(p, "rb") as fh:
        summary = make_reader(fh).get_summary()
    assert summary is not None and summary.statistics is not None
    assert summary.statistics.message_count == 1


def _pots(seq: int, t0_ns: int) -> bytes:
    m = pb.Potentiometers()
    m.header.seq, m.header.t0_ns, m.header.period_ns, m.header.n_samples = seq, t0_ns, 1_000_000, 10
    schemas.fill_channel(m.linkage_position, "ELP", "deg", "V", 1e-4, 0.0, list(range(seq, seq + 10)), [seq] * 10)
    return schemas.encode(m)


def test_official_reader_reads_every_message_and_index(tmp_path: Path) -> None:
    """Many chunks, two channels: the mcap package's reader finds every message
    by the summary and by the message indexes, with its sequence and times."""
    p = tmp_path / "c.mcap"
    with McapWriter(p, chunk_size=4096, fsync=False, schema_for=schemas.schema_for) as w:
        for i in range(3000):
            w.write("tlog/t/pots/data", "tlog.v1.Potentiometers", _pots(i, i * 10), 1000 + i, i * 10, i)
            if i % 7 == 0:
                w.write("tlog/t/event/x", "tlog.v1.Event", schemas.encode(pb.Event(seq=i)), 1000 + i, i, i // 7)
    with open(p, "rb") as fh:
        r = make_reader(fh)
        s = r.get_summary()
        assert s is not None and s.statistics is not None
        assert s.statistics.message_count == 3000 + 429
        assert s.statistics.chunk_count == len(s.chunk_indexes) > 10
        pots = [m for _s, c, m in r.iter_messages(topics=["tlog/t/pots/data"])]
    assert [m.sequence for m in pots] == list(range(3000))
    assert [m.log_time for m in pots] == [1000 + i for i in range(3000)]
    assert pots[1234].data == _pots(1234, 12340)
    # the other order of reading (by the indexes, reverse) agrees
    with open(p, "rb") as fh:
        rev = [m.log_time for _s, _c, m in make_reader(fh).iter_messages(reverse=True)]
    assert rev == sorted(rev, reverse=True) and len(rev) == 3429


def test_chunk_is_written_once_its_oldest_message_is_old(tmp_path: Path) -> None:
    """Nothing waits in memory longer than the flush interval: tick writes it."""
    p = tmp_path / "d.mcap"
    w = McapWriter(p, chunk_size=1 << 30, flush_interval_ns=500, fsync=False, schema_for=schemas.schema_for)
    w.write("tlog/t/event/x", "tlog.v1.Event", schemas.encode(pb.Event(seq=1)), 1000, 1)
    size0 = p.stat().st_size
    w.tick(1400)
    assert p.stat().st_size == size0 and w.chunks == 0
    w.tick(1500)
    assert w.chunks == 1 and p.stat().st_size > size0
    # a message that finds its chunk too old flushes at once
    w.write("tlog/t/event/x", "tlog.v1.Event", schemas.encode(pb.Event(seq=2)), 2000, 2)
    w.write("tlog/t/event/x", "tlog.v1.Event", schemas.encode(pb.Event(seq=3)), 2600, 3)
    assert w.chunks == 2
    w.close()
    assert [m.log_time_ns for m in read_messages(p)] == [1000, 2000, 2600]
