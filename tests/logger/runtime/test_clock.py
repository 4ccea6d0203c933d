"""The recording clock: monotonic time anchored to UTC, so a step of the
system clock (NTP, a GNSS time fix) neither makes log times jump nor splits
a file, and is recorded as an event with its size."""

from __future__ import annotations

import itertools
import time
from pathlib import Path

import zenoh

import schemas
from logger.runtime import bus
from logger.runtime.clock import STEP_NS, UtcClock
from logger.runtime.recorder import Recorder, RecorderNode
from schemas import pb
from storage.mcap_io import WriterOptions, read_decoded
from storage.recording import SplitMcapSink, SplitPolicy

HOUR_NS = 3600 * 10**9


class _SteppingWall:
    """The system's UTC, stepped by hand."""

    def __init__(self) -> None:
        self.offset_ns = 0

    def __call__(self) -> int:
        return time.time_ns() + self.offset_ns


def test_clock_steps_are_reported_once_with_their_size() -> None:
    mono = [10**12]
    wall = [1_700_000_000 * 10**9]
    c = UtcClock(monotonic_ns=lambda: mono[0], utc_ns=lambda: wall[0])
    t0 = c.now_ns()
    assert t0 == wall[0]
    mono[0] += 10**9
    wall[0] += 10**9 + STEP_NS // 2  # a slew: not a step
    assert c.now_ns() == t0 + 10**9 and c.clock_step_ns() == 0
    wall[0] -= HOUR_NS
    assert c.now_ns() == t0 + 10**9  # the log clock did not move back
    step = c.clock_step_ns()
    assert step == -HOUR_NS + STEP_NS // 2 and c.clock_step_ns() == 0  # measured from where it was last seen


def test_a_step_of_the_system_clock_mid_recording(tmp_path: Path) -> None:
    wall = _SteppingWall()
    clock = UtcClock(utc_ns=wall, monotonic_ns=time.monotonic_ns, anchor=(time.time_ns(), time.monotonic_ns()))
    s = zenoh.open(bus.zenoh_config(bus.BusConfig()))
    try:
        sink = SplitMcapSink(
            tmp_path,
            "rec",
            WriterOptions(fsync=False, schema_for=schemas.schema_for),
            SplitPolicy(duration_ns=600 * 10**9),
        )
        rec = Recorder("c", sink)
        sink.open(clock.now_ns())
        node = RecorderNode(s, rec, clock).start()
        pub = bus.control_publisher(s, bus.valve_key("c"))
        for i in range(300):
            if i == 100:
                wall.offset_ns = HOUR_NS  # NTP steps the clock an hour forwards
            if i == 200:
                wall.offset_ns = -HOUR_NS  # a GNSS time fix sets it back two
            pub.put(schemas.encode(pb.ValveCommand(seq=i, t_ns=i, command_v=4.0)))
            time.sleep(0.01)
        time.sleep(1.2)
        node.stop()
        pub.undeclare()
    finally:
        s.close()
    assert len(sink.files) == 1  # a forward step of an hour did not split a 10-minute file
    msgs = list(read_decoded(sink.files[0]))
    valve = [lt for topic, lt, _m in msgs if topic == "tlog/c/control/valve"]
    assert len(valve) == 300
    assert all(b >= a for a, b in itertools.pairwise(valve))
    assert valve[-1] - valve[0] < 60 * 10**9  # seconds of recording, not hours
    steps = [m for topic, _lt, m in msgs if topic == "tlog/c/event/clock"]
    assert [m.kind for m in steps] == [pb.CLOCK_STEPPED, pb.CLOCK_STEPPED]
    assert "+3600.0" in steps[0].text and "-7200.0" in steps[1].text
