"""The recorder: every message into MCAP, decodable with the file's own
schemas, malformed payloads kept, gaps counted, split files seamless, and
nothing older than a second lost to a kill -9."""

from __future__ import annotations

import random
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import zenoh

import schemas
from fieldsim import FieldSpec, SimSpec
from fieldsim.rig import UTC_EPOCH_NS
from logger.runtime import bus
from logger.runtime.clock import FollowClock, ManualClock
from logger.runtime.record import RecordOptions, RecordSession
from logger.runtime.recorder import Recorder
from logger.runtime.session import LiveSim
from processing.blocks import ChainBlock
from schemas import pb
from storage.mcap_io import META_ACCOUNTING, WriterOptions, read_decoded, read_messages, read_metadata
from storage.mcap_scan import describe, recover
from storage.recording import SplitMcapSink, SplitPolicy

#: a long file: the test command starts it first (tests/conftest.py)
pytestmark = pytest.mark.slow

T0 = UTC_EPOCH_NS


def _valve(seq: int) -> bytes:
    return schemas.encode(pb.ValveCommand(seq=seq, t_ns=seq * 10_000_000, command_v=4.2))


def test_chain_messages_are_checked_whole_and_stamped_from_their_header(tmp_path: Path) -> None:
    """The chains' messages (checked by the compiled codec where it is built):
    a good block is written with its header's sequence and sample time; one
    damaged where only a whole parse sees it (a tag of six bytes, a unit that
    is not UTF-8) is refused as protobuf refuses it, and its sequence is a gap."""
    from processing.blocks import ChannelData
    from schemas.codec import encode_block

    def pins(seq: int, unit: str = "kN") -> bytes:
        b = ChainBlock("pins", seq, T0 + seq * 10_000_000, 1_000_000, 10, "sim", "t")
        b.channels["LLP"] = ChannelData(
            "LLP", unit, "V", 0.001, 0.0, np.arange(10, dtype=np.int64), np.linspace(0, 1, 10), np.zeros(10, np.uint32)
        )
        return encode_block(b)

    from schemas import codec
    from schemas.codec import chain_stamp

    good = [pins(k) for k in range(4)]
    if codec.COMPILED:  # the recorder's own check of a chain message: the compiled stamp answers it
        assert chain_stamp("pins", good[3]) == (3, T0 + 30_000_000)
        assert chain_stamp("pins", bytes([0x8A, 0x80, 0x80, 0x80, 0x80, 0x00]) + good[1][1:]) is None
    long_tag = bytes([0x8A, 0x80, 0x80, 0x80, 0x80, 0x00]) + good[1][1:]  # field 1 of six bytes, then the same
    bad_unit = pins(2, "k\u00e9").replace("k\u00e9".encode(), b"k\xff\xfe"[:3])
    with pytest.raises(schemas.DecodeError):
        schemas.decode(pb.DraughtPins, long_tag)
    with pytest.raises(schemas.DecodeError):
        schemas.decode(pb.DraughtPins, bad_unit)
    sink = SplitMcapSink(tmp_path, "rec", WriterOptions(fsync=False, schema_for=schemas.schema_for))
    rec = Recorder("t", sink, {"tractor": "T"})
    sink.open(T0)
    for k, payload in enumerate([good[0], long_tag, bad_unit, good[3]]):
        rec.ingest("tlog/t/pins/data", payload, T0 + k)
    rec.close()
    c = rec.counts()["tlog/t/pins/data"]
    assert (c.received, c.written, c.rejected, c.gaps, c.missing) == (4, 2, 2, 1, 2)
    written = [m for m in read_messages(sink.files[0]) if m.topic == "tlog/t/pins/data"]
    assert [m.data for m in written] == [good[0], good[3]]
    assert [m.sequence for m in written] == [0, 3]
    assert [m.publish_time_ns for m in written] == [T0, T0 + 30_000_000]


def test_malformed_and_unknown_payloads_are_kept_and_gaps_counted(tmp_path: Path) -> None:
    sink = SplitMcapSink(tmp_path, "rec", WriterOptions(fsync=False, schema_for=schemas.schema_for))
    rec = Recorder("t", sink, {"tractor": "T"})
    sink.open(T0)
    clock = ManualClock(T0)
    for seq in (0, 1, 2, 5, 6, 4, 7, 0, 1):  # 3 and 4 missing, 4 comes late; then the publisher restarts
        clock.advance(1000)
        rec.ingest("tlog/t/control/valve", _valve(seq), clock.now_ns())
    rec.ingest("tlog/t/pins/data", b"\xff\xff\xff garbage", clock.now_ns())
    rec.ingest("tlog/t/wheel/speed", b"abc", clock.now_ns())
    rec.close()
    c = rec.counts()
    v = c["tlog/t/control/valve"]
    assert (v.received, v.written, v.gaps, v.missing, v.out_of_order, v.restarts) == (9, 9, 1, 1, 1, 1)
    assert c["tlog/t/pins/data"].rejected == 1 and c["tlog/t/pins/data"].written == 0
    assert c["tlog/t/wheel/speed"].rejected == 1
    f = sink.files[0]
    rejected = [m for t, _lt, m in read_decoded(f) if t == "tlog/t/_rejected"]
    assert [r.key for r in rejected] == ["tlog/t/pins/data", "tlog/t/wheel/speed"]
    assert rejected[0].payload == b"\xff\xff\xff garbage" and "DraughtPins" in rejected[0].error
    assert "no tlog schema" in rejected[1].error
    acc = read_metadata(f)[META_ACCOUNTING]
    assert acc["tlog/t/control/valve"].startswith("received=9,written=9,rejected=0,gaps=1,missing=1,out_of_order=1")
    info = describe(f)
    by = {ch.topic: ch for ch in info.channels}
    assert by["tlog/t/control/valve"].gaps == 1 and by["tlog/t/_rejected"].messages == 2
    # publish time is the sample time, log time the receipt
    msgs = [m for m in read_messages(f) if m.topic == "tlog/t/control/valve"]
    assert [m.publish_time_ns for m in msgs][:3] == [0, 10_000_000, 20_000_000]
    assert [m.log_time_ns for m in msgs][:3] == [T0 + 1000, T0 + 2000, T0 + 3000]


def _values_equal(block: ChainBlock, msg: object) -> None:
    from schemas.codec import msg_to_block

    got = msg_to_block(block.chain, msg)  # type: ignore[arg-type]
    assert got.t0_ns == block.t0_ns and got.n == block.n
    if block.chain == "gnss":
        assert got.gnss is not None and block.gnss is not None
        assert got.gnss.lat_deg == block.gnss.lat_deg and got.gnss.lon_deg == block.gnss.lon_deg
        return
    for name, c in block.channels.items():
        g = got.channels[name]
        np.testing.assert_array_equal(g.counts, c.counts)
        np.testing.assert_array_equal(g.value, c.value.astype(np.float32))
        np.testing.assert_array_equal(g.flags, c.flags)


def test_live_recording_decodes_with_its_own_schemas_and_splits_seamlessly(preset, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    """The simulated tractor recorded twice at once, unsplit and split every
    3 s: the unsplit file decodes (mcap + the schemas inside only) to exactly
    what the publishers sent, and the split files' union equals it."""
    spec = SimSpec(seed=3, field=FieldSpec(passes=1, length_m=60))
    published: dict[tuple[str, int], ChainBlock] = {}
    with LiveSim(preset, spec, speed=4.0, tractor="mf8480") as live:
        assert live.sensors is not None
        for p in live.sensors.publishers.values():
            p.on_block = lambda b: published.__setitem__((b.chain, b.seq), b)
        clock = FollowClock(T0, lambda: live.source.sim_t_ns)
        wo = WriterOptions(fsync=False, schema_for=schemas.schema_for)
        one = RecordSession(
            live.sessions[0],
            preset,
            "mf8480",
            RecordOptions(tmp_path / "one", writer=wo, min_free_bytes=0),
            clock,
            "sim",
        ).start()
        split = RecordSession(
            live.sessions[0],
            preset,
            "mf8480",
            RecordOptions(tmp_path / "split", SplitPolicy(duration_ns=3 * 10**9), 0, wo),
            clock,
            "sim",
        ).start()
        live.run(10.0)
        s1, s2 = one.stop(), split.stop()
    assert s1.totals.gaps == 0 and s1.totals.rejected == 0 and s1.totals.received == s1.totals.written
    f = s1.files[0]
    n_chain = 0
    for topic, _lt, msg in read_decoded(f):
        parts = topic.split("/")
        if parts[-1] == "data":
            blk = published[(parts[2], msg.header.seq)]
            _values_equal(blk, msg)
            n_chain += 1
    assert n_chain == len(published) > 2000
    assert len(s2.files) >= 3

    def key(m):  # type: ignore[no-untyped-def]
        return (m.topic, m.publish_time_ns, m.sequence, m.data)

    whole = sorted(key(m) for m in read_messages(f))
    parts = sorted(key(m) for g in s2.files for m in read_messages(g))
    assert parts == whole


def _publisher(endpoint: str, stop: threading.Event, log: list[tuple[int, float]]) -> threading.Thread:
    """Potentiometer-sized messages at about 2 kHz; each put's seq and monotonic time."""

    def run() -> None:
        s = bus.open_session(bus.BusConfig(listen=(endpoint,)))
        pub = bus.sensor_publisher(s, bus.chain_key("crash", "pots"))
        m = pb.Potentiometers()
        schemas.fill_channel(m.linkage_position, "ELP", "deg", "V", 1e-4, 0.0, range(10), range(10))
        seq = 0
        next_t = time.monotonic()
        while not stop.is_set():
            m.header.seq = seq
            m.header.t0_ns = seq * 10_000_000
            pub.put(schemas.encode(m))
            log.append((seq, time.monotonic()))
            seq += 1
            next_t += 0.0005
            d = next_t - time.monotonic()
            if d > 0:
                time.sleep(d)
        pub.undeclare()
        s.close()

    t = threading.Thread(target=run, daemon=True)
    t.start()
    return t


def test_kill_9_loses_at_most_the_last_second(tmp_path: Path, endpoint: str) -> None:
    """`tlog node recorder` killed with SIGKILL at 10 random moments: each cut
    file recovers, reads to the end, and holds every message published more
    than one second before the kill."""
    rnd = random.Random(11)
    exe = Path(sys.prefix) / "bin" / "tlog"
    stop = threading.Event()
    log: list[tuple[int, float]] = []
    pub = _publisher(endpoint, stop, log)
    try:
        for k in range(10):
            out = tmp_path / f"run{k}"
            ready = tmp_path / f"ready{k}"
            p = subprocess.Popen(
                [
                    str(exe),
                    "node",
                    "recorder",
                    "--connect",
                    endpoint,
                    "--tractor",
                    "crash",
                    "--out",
                    str(out),
                    "--min-free",
                    "0",
                    "--ready-file",
                    str(ready),
                ],
                stdout=subprocess.PIPE,
                stderr=subprocess.STDOUT,
            )
            deadline = time.monotonic() + 60
            while not ready.exists() and p.poll() is None and time.monotonic() < deadline:
                time.sleep(0.02)
            if not ready.exists():  # fail, never hang on a recorder that did not start
                p.kill()
                pytest.fail(f"kill {k}: the recorder was not ready in 60 s: {p.communicate(timeout=10)[0]!r}")
            t_ready = time.monotonic()
            time.sleep(rnd.uniform(2.0, 4.0))
            t_kill = time.monotonic()
            p.send_signal(signal.SIGKILL)
            p.wait(10)
            files = sorted(out.glob("*.mcap"))
            assert len(files) == 1
            fixed = recover(files[0], tmp_path / f"fixed{k}.mcap")
            assert not fixed.source.finalised
            seqs = [msg.header.seq for _t, _lt, msg in read_decoded(tmp_path / f"fixed{k}.mcap")]
            assert seqs, f"kill {k}: nothing recovered"
            # from half a second after the recorder subscribed (the subscription has reached the
            # publisher) to one second before the kill: every message is in the recovered file
            due = [s for s, t in list(log) if t_ready + 0.5 < t < t_kill - 1.0]
            assert len(due) > 500
            got = set(seqs)
            missing = [s for s in due if s not in got]
            assert not missing, f"kill {k}: {len(missing)} messages published over 1 s before the kill are missing"
            assert seqs == sorted(seqs)
    finally:
        stop.set()
        pub.join(5)


@pytest.mark.parametrize("capacity", [16])
def test_a_full_queue_slows_the_publisher_and_loses_nothing(tmp_path: Path, capacity: int) -> None:
    """A tiny FIFO: Zenoh waits, the recorder still gets every message."""
    from logger.runtime.recorder import RecorderNode

    s = zenoh.open(bus.zenoh_config(bus.BusConfig()))
    try:
        sink = SplitMcapSink(tmp_path, "rec", WriterOptions(fsync=False, schema_for=schemas.schema_for))
        rec = Recorder("q", sink)
        sink.open(T0)
        node = RecorderNode(s, rec, ManualClock(T0), capacity=capacity).start()
        pub = bus.control_publisher(s, bus.valve_key("q"))
        for i in range(5000):
            pub.put(_valve(i))
        node.stop()
        pub.undeclare()
    finally:
        s.close()
    assert [m.sequence for m in read_messages(sink.files[0])] == list(range(5000))


def test_offline_simulated_recording_is_what_the_publishers_would_send(preset, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    """The benchmarks' long recordings: 10-sample chain blocks, numbered without gaps, controller outputs beside."""
    from logger.offline.simfile import write_simulated_recording

    s = write_simulated_recording(
        preset,
        SimSpec(seed=2),
        3.0,
        RecordOptions(tmp_path, writer=WriterOptions(fsync=False, schema_for=schemas.schema_for), min_free_bytes=0),
    )
    assert s.totals.gaps == 0 and s.totals.rejected == 0
    c = s.counts
    assert c["tlog/mf8480/pots/data"].written == 300 and c["tlog/mf8480/fuel/data"].written == 30
    assert c["tlog/mf8480/control/valve"].written == 300 and c["tlog/mf8480/derived/state"].written == 150
    blocks = [m for t, _lt, m in read_decoded(s.files[0]) if t == "tlog/mf8480/pins/data"]
    assert [b.header.seq for b in blocks] == list(range(300))
    assert all(b.header.n_samples == 10 and len(b.left.value) == 10 for b in blocks)
    t0 = blocks[0].header.t0_ns
    assert [b.header.t0_ns - t0 for b in blocks[:3]] == [0, 10_000_000, 20_000_000]
