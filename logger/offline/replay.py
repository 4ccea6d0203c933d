"""Replay: a recording's sensor messages back onto Zenoh under their original
key expressions (or another tractor's), with the original timing scaled by a
rate, so a live controller, recorder or display cannot tell them from a
tractor. The payloads are the recorded bytes, untouched.

Time comes from an injectable clock (a ManualClock in the tests: no sleeping).
"""

from __future__ import annotations

import os
import re
import threading
from collections import Counter
from collections.abc import Iterator
from dataclasses import dataclass, field

import zenoh

from logger.runtime import bus
from logger.runtime.clock import Clock
from storage.mcap_scan import ScanReport, scan

#: what replay sends by default: the sensor chains and CAN traffic, not the controller's outputs
SENSOR_TOPICS = r"^tlog/[^/]+/([a-z]+/data|can/[^/]+)$"


@dataclass
class ReplayOptions:
    rate: float = 1.0  # 0: as fast as possible (--max)
    loop: bool = False
    start_offset_s: float = 0.0
    until_s: float | None = None
    topics: str = SENSOR_TOPICS
    exclude: str | None = None
    remap: str | None = None


@dataclass
class ReplaySummary:
    published: Counter[str] = field(default_factory=Counter)
    loops: int = 0
    span_s: float = 0.0
    problems: list[str] = field(default_factory=list)

    @property
    def messages(self) -> int:
        return sum(self.published.values())


class ReplayControl:
    """Pause, resume and single steps (the keys of an interactive replay)."""

    def __init__(self) -> None:
        self.running = threading.Event()
        self.running.set()
        self._steps = threading.Semaphore(0)

    def toggle(self) -> None:
        if self.running.is_set():
            self.running.clear()
        else:
            self.running.set()

    def step(self) -> None:
        """While paused: let one more message go."""
        self._steps.release()

    def wait(self, stop: threading.Event) -> bool:
        """Until running or a step is granted; False when ``stop`` came first."""
        while not self.running.is_set():
            if stop.is_set():
                return False
            if self._steps.acquire(timeout=0.05):
                return True
        return not stop.is_set()


def remap_key(key: str, tractor: str | None) -> str:
    if tractor is None:
        return key
    parts = key.split("/", 2)
    return f"tlog/{tractor}/{parts[2]}" if len(parts) == 3 and parts[0] == "tlog" else key


def recorded(
    files: list[str | os.PathLike[str]], opts: ReplayOptions, problems: list[str]
) -> Iterator[tuple[str, bytes, int]]:
    """(key, payload, log time) of the selected messages of ``files`` in order."""
    want = re.compile(opts.topics)
    drop = re.compile(opts.exclude) if opts.exclude else None
    t_first: int | None = None
    for f in files:
        rep = ScanReport(os.fspath(f))
        for m in scan(f, rep):
            ch = rep.channels.get(m.channel_id)
            if ch is None:
                continue
            if t_first is None:
                t_first = m.log_time_ns
            rel = (m.log_time_ns - t_first) / 1e9
            if rel < opts.start_offset_s:
                continue
            if opts.until_s is not None and rel > opts.until_s:
                break
            if not want.search(ch.topic) or (drop is not None and drop.search(ch.topic)):
                continue
            yield ch.topic, m.data, m.log_time_ns
        if not rep.finalised or rep.damaged_chunks:
            problems.append(
                f"{rep.path}: {rep.stopped or 'not finalised'}; {len(rep.damaged_chunks)} damaged chunks"
                " skipped, everything before them replayed"
            )


class Replayer:
    """Publishes recordings on ``session`` paced by ``clock``."""

    def __init__(
        self,
        session: zenoh.Session,
        files: list[str | os.PathLike[str]],
        opts: ReplayOptions,
        clock: Clock,
        control: ReplayControl | None = None,
    ) -> None:
        self.session = session
        self.files = files
        self.opts = opts
        self.clock = clock
        self.control = control or ReplayControl()
        self._pubs: dict[str, zenoh.Publisher] = {}

    def _pub(self, key: str) -> zenoh.Publisher:
        p = self._pubs.get(key)
        if p is None:
            p = self._pubs[key] = bus.sensor_publisher(self.session, key)
        return p

    def run(self, stop: threading.Event | None = None) -> ReplaySummary:
        stop = stop or threading.Event()
        out = ReplaySummary()
        rate = self.opts.rate
        ctl = self.control
        try:
            while not stop.is_set():
                start_wall = self.clock.now_ns()
                t0: int | None = None
                last = 0
                for key, payload, log_ns in recorded(self.files, self.opts, out.problems):
                    if t0 is None:
                        t0 = log_ns
                    if not ctl.running.is_set():
                        paused_at = self.clock.now_ns()
                        if not ctl.wait(stop):
                            break
                        start_wall += self.clock.now_ns() - paused_at  # the pause does not count
                    elif rate > 0 and not self.clock.sleep_until_ns(start_wall + int((log_ns - t0) / rate), stop):
                        break
                    if stop.is_set():
                        break
                    k = remap_key(key, self.opts.remap)
                    self._pub(k).put(payload)
                    out.published[k] += 1
                    last = log_ns
                if t0 is not None:
                    out.span_s = max(out.span_s, (last - t0) / 1e9)
                out.loops += 1
                if not self.opts.loop or t0 is None:
                    break
        finally:
            for p in self._pubs.values():
                p.undeclare()
            self._pubs = {}
        return out
