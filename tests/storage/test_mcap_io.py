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
    with McapWriter(p) as w:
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
    with pytest.raises(RuntimeError), McapWriter(p) as w:
        w.write("k", "tlog.v1.Event", schemas.encode(pb.Event(seq=1)), 1, 1)
        raise RuntimeError("boom")
    with open(p, "rb") as fh:
        summary = make_reader(fh).get_summary()
    assert summary is not None and summary.statistics is not None
    assert summary.statistics.message_count == 1
