"""The live loop on the simulated tractor: sensor publishers, controller and
valve over real Zenoh sessions, paced in (scaled) real time."""

from __future__ import annotations

import re
import threading
import time
from dataclasses import dataclass, field
from types import TracebackType
from typing import Any

import zenoh

from logger import bus
from logger.clock import Clock, WallClock
from logger.nodes import ControllerNode, SensorNode, ValveNode
from logger.sources.sim import SimSource
from processing.config import Config
from processing.simulator import SimSpec


def tractor_id(config: Config) -> str:
    """The tractor's name as a key-expression segment (``MF 8480`` -> ``mf8480``)."""
    return re.sub(r"[^a-z0-9_-]+", "", config.tractor.name.lower()) or "tractor"


@dataclass
class LiveSummary:
    sim_time_s: float
    wall_time_s: float
    published: dict[str, int]
    samples: dict[str, int]
    commands: int
    valve_received: int
    derived: int
    faults_raised: list[str]
    rejected: dict[str, int]
    figures: dict[str, Any] = field(default_factory=dict)
    error: str = ""


class LiveSim:
    """Everything of ``tlog sim run`` (and, with a recorder, ``tlog record``).

    ``sessions`` opens the sensor/valve side and the controller on separate
    Zenoh sessions (the controller connecting to the first's endpoint) when
    two bus configurations are given; one shared session otherwise."""

    def __init__(
        self,
        config: Config,
        spec: SimSpec,
        speed: float = 1.0,
        bus_config: bus.BusConfig | None = None,
        controller_bus: bus.BusConfig | None = None,
        tractor: str | None = None,
        clock: Clock | None = None,
        controller: bool = True,
    ) -> None:
        self.config = config
        self.spec = spec
        self.tractor = tractor or tractor_id(config)
        self.bus_config = bus_config or bus.BusConfig()
        self.controller_bus = controller_bus
        self.source = SimSource(config, spec, speed=speed, clock=clock or WallClock())
        self.want_controller = controller
        self.sessions: list[zenoh.Session] = []
        self.sensors: SensorNode | None = None
        self.controller: ControllerNode | None = None
        self.valve: ValveNode | None = None

    def __enter__(self) -> LiveSim:
        s = bus.open_session(self.bus_config)
        self.sessions.append(s)
        cs = s
        if self.controller_bus is not None:
            cs = bus.open_session(self.controller_bus)
            self.sessions.append(cs)
        if self.want_controller:
            self.controller = ControllerNode(cs, self.config, self.tractor)
        self.valve = ValveNode(s, self.tractor, self.source.valve_command)
        self.sensors = SensorNode(s, self.source, self.config, self.tractor)
        if self.controller_bus is not None:
            time.sleep(0.3)  # let the second session's subscriptions reach the first
        return self

    def start(self) -> None:
        assert self.sensors is not None
        self.sensors.start()

    def run(self, duration_s: float | None = None, stop: threading.Event | None = None) -> LiveSummary:
        """Run until the field ends, ``duration_s`` of simulated time, or ``stop``."""
        t0 = time.monotonic()
        if duration_s is not None:
            self.source.duration_ns = int(duration_s * 1e9)
        self.start()
        assert self.sensors is not None
        while not self.sensors.finished.wait(0.1):
            if stop is not None and stop.is_set():
                break
        self.sensors.close()
        time.sleep(0.05)  # let the last command arrive
        return self.summary(time.monotonic() - t0)

    def summary(self, wall_s: float) -> LiveSummary:
        assert self.sensors is not None and self.valve is not None
        c = self.controller
        return LiveSummary(
            sim_time_s=self.source.sim_t_ns / 1e9,
            wall_time_s=wall_s,
            published={k: p.messages for k, p in self.sensors.publishers.items()},
            samples={k: p.samples for k, p in self.sensors.publishers.items()},
            commands=c.core.counts["commands"] if c else 0,
            valve_received=self.valve.received,
            derived=c.seq["derived"] if c else 0,
            faults_raised=[
                f"{e.t_ns / 1e9:.2f}s {e.channel}: {e.text}"
                for e in (c.events if c else [])
                if e.kind == "fault_raised"
            ],
            rejected=dict(c.rejected) if c else {},
            figures=self.source.stats.as_dict(),
            error=repr(self.sensors.error) if self.sensors.error else "",
        )

    def __exit__(self, et: type[BaseException] | None, ev: BaseException | None, tb: TracebackType | None) -> None:
        if self.sensors is not None:
            self.sensors.close()
        for node in (self.controller, self.valve):
            if node is not None:
                node.close()
        for s in self.sessions:
            s.close()
