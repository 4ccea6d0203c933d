"""Lists that grow with time are bounded: the controller node's events, the
recorder's keys, the MCAP writer's chunk indexes, the pass log's files."""

from __future__ import annotations

import tracemalloc
from pathlib import Path

import schemas
from logger.runtime import bus
from logger.runtime.nodes import EVENTS_KEPT, ControllerNode
from logger.runtime.recorder import MAX_KEYS, OTHER_KEYS, Recorder
from schemas import pb
from storage.mcap_io import McapWriter, WriterOptions, read_decoded
from storage.recording import SplitMcapSink


def test_controller_node_keeps_the_newest_events_and_counts_them_all(preset) -> None:  # type: ignore[no-untyped-def]
    s = bus.open_session(bus.BusConfig())
    try:
        node = ControllerNode(s, preset, "bounded")
        n = 3 * EVENTS_KEPT
        for _ in range(n):
            node.handle("pins", b"\xff\xff\xff not a block")  # each one a rejected_input event
        assert len(node.events) == EVENTS_KEPT
        assert node.event_counts["rejected_input"] == n and node.seq["event"] == n
        assert node.rejected[bus.chain_key("bounded", "pins")] == n
        node.close()
    finally:
        s.close()


def test_recorder_keys_beyond_the_limit_are_rejected_under_one_key(tmp_path: Path) -> None:
    sink = SplitMcapSink(tmp_path, "keys", WriterOptions(fsync=False, schema_for=schemas.schema_for))
    rec = Recorder("t", sink)
    sink.open(1)
    for i in range(MAX_KEYS + 200):
        rec.ingest(f"tlog/t/junk/{i}", b"x", 10 + i)
    rec.close()
    assert len(rec.routes) <= MAX_KEYS + 1
    other = rec.counts()[f"tlog/t/{OTHER_KEYS}"]
    assert other.received == other.rejected > 200 - 2
    assert rec.totals().received == MAX_KEYS + 200
    kept = [m for t, _lt, m in read_decoded(sink.files[0]) if t == "tlog/t/_rejected"]
    assert len(kept) == MAX_KEYS + 200 and kept[-1].key == f"tlog/t/junk/{MAX_KEYS + 199}"


def test_the_writers_chunk_indexes_do_not_stay_in_memory(tmp_path: Path) -> None:
    p = tmp_path / "many-chunks.mcap"
    payload = schemas.encode(pb.ValveCommand(seq=1, t_ns=1, command_v=4.0))
    w = McapWriter(p, fsync=False, chunk_size=1, schema_for=schemas.schema_for)  # a chunk per message
    keys = [f"tlog/t/event/k{i}" for i in range(4)]

    def write(n: int, t0: int) -> None:
        for i in range(n):
            for k in keys:
                w.write(k, "tlog.v1.ValveCommand", payload, t0 + i, t0 + i)

    tracemalloc.start()
    write(200, 0)
    before = tracemalloc.take_snapshot()
    write(2000, 10_000)
    after = tracemalloc.take_snapshot()
    tracemalloc.stop()
    grown = sum(d.size_diff for d in after.compare_to(before, "filename"))
    w.close()
    # 8,000 chunks more: as objects their indexes took about 1 KiB each; now nothing stays
    assert grown < 200_000, grown
    from mcap.reader import make_reader

    with open(p, "rb") as fh:
        r = make_reader(fh)
        summary = r.get_summary()
        assert summary is not None and len(summary.chunk_indexes) == 4 * 2200
        assert sum(1 for _ in r.iter_messages()) == 4 * 2200
