"""The live loop's wiring, one for the simulated tractor and for hardware:
each source in a sensor node of its own (its own thread, a publisher per
chain it delivers, its other messages as they are), the controller, and the
simulated linkage valve where a source takes valve commands (the simulated
tractor), over real Zenoh sessions."""

from __future__ import annotations

import re
import threading
import time
from dataclasses import dataclass, field
from types import TracebackType
from typing import Any

import zenoh

from fieldsim import SimSpec
from logger.runtime import bus
from logger.runtime.clock import Clock, FollowClock, WallClock
from logger.runtime.nodes import ControllerNode, SensorNode, ValveNode
from logger.runtime.sources import Source, SourceError, open_source
from logger.runtime.sources.sim import SimSource
from processing.config import Config
from processing.hitchmap import HitchMap


def _sim_clock(src: Any) -> FollowClock:
    """The simulated tractor's own time (ns since it started)."""
    return FollowClock(0, lambda: int(src.sim_t_ns))


def with_hitch_map(config: Config, hitch_map: HitchMap) -> Config:
    """The configuration with its hitch map (``[tractor] hitch_map_*``; its TOML text too)."""
    import dataclasses
    import re as _re

    tr = dataclasses.replace(
        config.tractor,
        hitch_map_coeffs=tuple(float(c) for c in hitch_map.coeffs),
        hitch_map_pct_min=float(hitch_map.pct_min),
        hitch_map_pct_max=float(hitch_map.pct_max),
    )
    text = config.text
    if text:
        # the TOML attached to the recording says it too (the JSON is what verification loads)
        lines = "".join(f"{k} = {v!r}\n" for k, v in (
            ("hitch_map_coeffs", list(tr.hitch_map_coeffs)),
            ("hitch_map_pct_min", tr.hitch_map_pct_min), ("hitch_map_pct_max", tr.hitch_map_pct_max),
        ))  # fmt: skip
        text = _re.sub(r"(?m)^\s*hitch_map_(coeffs|pct_min|pct_max)\s*=.*\n", "", text)
        text = _re.sub(r"(?m)^\[tractor\]\s*\n", lambda m: m.group(0) + lines, text, count=1)
    return dataclasses.replace(config, tractor=tr, text=text)


def tractor_id(config: Config) -> str:
    """The tractor's name as a key-expression segment (``MF 8480`` -> ``mf8480``)."""
    return re.sub(r"[^a-z0-9_-]+", "", config.tractor.name.lower()) or "tractor"


def open_sources(config: Config, names: list[str], cli_options: dict[str, dict[str, Any]]) -> list[Source]:
    """Open each named source with its [inputs.<name>] options, overridden by
    the command line's; chains delivered by two sources are an error."""
    opened: list[Source] = []
    try:
        for name in names:
            opts = {**config.inputs.get(name, {}), **cli_options.get(name, {})}
            opened.append(open_source(name, config, **opts))
        owner: dict[str, str] = {}
        for s in opened:
            for c in s.chains:
                if c in owner:
                    raise SourceError(f"chain {c!r} would come from both {owner[c]!r} and {s.name!r}")
                owner[c] = s.name
    except BaseException:
        for s in opened:
            s.close()
        raise
    return opened


@dataclass
class LiveSummary:
    sim_time_s: float
    wall_time_s: float
    published: dict[str, int]
    samples: dict[str, int]
    commands: int
    valve_received: int
    derived: int
    #: the newest faults raised (at most ``nodes.EVENTS_KEPT``; ``faults`` counts them all)
    faults_raised: list[str]
    rejected: dict[str, int]
    figures: dict[str, Any] = field(default_factory=dict)
    error: str = ""
    faults: int = 0


class LiveSession:
    """Sensor nodes for ``sources``, the controller (when any source delivers
    chains) and a valve node for each source that takes valve commands.

    The sensor and valve side and the controller run on separate Zenoh
    sessions (the controller connecting to the first's endpoint) when
    ``controller_bus`` is given; on one shared session otherwise. Leaving the
    context closes the nodes, the sources and the sessions."""

    def __init__(
        self,
        config: Config,
        sources: list[Source],
        *,
        bus_config: bus.BusConfig | None = None,
        controller_bus: bus.BusConfig | None = None,
        tractor: str | None = None,
        controller: bool = True,
    ) -> None:
        self.config = config
        self.sources = sources
        self.tractor = tractor or tractor_id(config)
        self.bus_config = bus_config or bus.BusConfig()
        self.controller_bus = controller_bus
        self.want_controller = controller
        self.sessions: list[zenoh.Session] = []
        self.nodes: list[SensorNode] = []
        self.controller: ControllerNode | None = None
        self.valves: list[ValveNode] = []
        #: in place of a source's own valve: (apply, handback) of another output (the tractor's hitch command)
        self.valve_output: tuple[Any, Any] | None = None

    def __enter__(self) -> LiveSession:
        s = bus.open_session(self.bus_config)
        self.sessions.append(s)
        cs = s
        if self.controller_bus is not None:
            cs = bus.open_session(self.controller_bus)
            self.sessions.append(cs)
        if self.want_controller and any(src.chains for src in self.sources):
            self.controller = ControllerNode(cs, self.config, self.tractor)
        for src in self.sources:
            apply = getattr(src, "valve_command", None)  # the simulated tractor's linkage valve
            if apply is not None:
                clock = _sim_clock(src) if getattr(src, "sim_t_ns", None) is not None else None
                handback = getattr(src, "hand_back", None)
                if self.valve_output is not None:
                    apply, handback = self.valve_output
                self.valves.append(
                    ValveNode(
                        s,
                        self.tractor,
                        apply,
                        handback,
                        self.config.valve.watchdog_ms,
                        # in the simulated tractor's process: its time, so that a pause is not a dead controller
                        clock=clock,
                    )
                )
        self.nodes = [SensorNode(s, src, self.config, self.tractor) for src in self.sources]
        if self.controller_bus is not None:
            time.sleep(0.3)  # let the second session's subscriptions reach the first
        return self

    @property
    def valve(self) -> ValveNode | None:
        return self.valves[0] if self.valves else None

    def start(self) -> None:
        for n in self.nodes:
            n.start()

    def finished(self) -> bool:
        """Every source has ended (or failed)."""
        return all(n.finished.is_set() for n in self.nodes)

    @property
    def error(self) -> BaseException | None:
        return next((n.error for n in self.nodes if n.error is not None), None)

    def stop_sources(self) -> None:
        for n in self.nodes:
            n.close()

    def __exit__(self, et: type[BaseException] | None, ev: BaseException | None, tb: TracebackType | None) -> None:
        self.stop_sources()
        cmd = getattr(self, "commander", None)
        if cmd is not None:
            cmd.close()
            cmd.bus.shutdown()
        for node in (self.controller, *self.valves):
            if node is not None:
                node.close()
        for src in self.sources:
            src.close()
        for s in self.sessions:
            s.close()


class LiveSim(LiveSession):
    """The live loop on the simulated tractor (``tlog sim run``; with a
    recorder, ``tlog record``), paced in (scaled) real time."""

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
        tractor_bus: str | None = None,
        hitch_map: HitchMap | None = None,
    ) -> None:
        """``tractor_bus="isobus"``: the simulated tractor's own ECU on a python-can
        bus across processes (``tlog_udp``), its frames recorded by a CAN source
        beside it, and tlog's hitch command sent as 65090 through
        :class:`logger.runtime.isobus.HitchCommander` where the ECU offers it
        (the valve node's output; the tractor's own position control holds
        the hitch otherwise). ``hitch_map``: the position-to-alpha map (fitted
        on the simulated calibration drive when not given)."""
        self.tractor_bus = tractor_bus
        self.commander: Any = None
        self.hitch_map = hitch_map
        sources: list[Source] = []
        if tractor_bus not in (None, "isobus"):
            raise SourceError(f"tractor bus {tractor_bus!r}: the simulated tractor offers 'isobus'")
        if tractor_bus == "isobus":
            import random

            from fieldsim import with_hitch

            if spec.hitch.mode == "tlog":
                spec = with_hitch(spec, "position", spec.hitch.dial)  # the tractor's own control until commanded
            # a group and port of its own: another session on the machine never hears this tractor
            channel = f"239.74.{random.randrange(256)}.{random.randrange(1, 255)}:{random.randrange(45000, 46000)}"
            if config.tractor.profile == "isobus" and hitch_map is None:
                from trials.hitchmap import calibrate_on_sim

                # the documented drive through the hitch's range, on the simulated tractor: its map configured
                self.hitch_map = hitch_map = calibrate_on_sim(config, spec)
            if config.tractor.profile == "isobus":
                assert hitch_map is not None
                config = with_hitch_map(config, hitch_map)
            self.source = SimSource(
                config, spec, speed=speed, clock=clock or WallClock(),
                isobus_interface="tlog_udp", isobus_channel=channel,
                # the isobus profile: a GNSS receiver beside the tractor's own messages, nothing of the retrofit
                only_chains=("gnss",) if config.tractor.profile == "isobus" else None,
            )  # fmt: skip
            src = self.source
            # the frames stamped on the simulated tractor's sample clock, as its chains are
            can_clock = FollowClock(src.t0_ns, lambda: int(src.sim_t_ns))
            sources = [self.source, open_source("can", config, interface="tlog_udp", channel=channel, clock=can_clock)]
        else:
            if config.tractor.profile == "isobus":
                raise SourceError("the isobus profile needs the tractor's own messages: --tractor-bus isobus")
            self.source = SimSource(config, spec, speed=speed, clock=clock or WallClock())
            sources = [self.source]
        self.spec = spec
        super().__init__(
            config,
            sources,
            bus_config=bus_config,
            controller_bus=controller_bus,
            tractor=tractor,
            controller=controller,
        )
        if tractor_bus == "isobus":
            self._isobus(channel)

    def _isobus(self, channel: str) -> None:
        import can

        from logger.runtime.isobus import HitchCommander, alpha_for_volts_of, on_valve
        from trials.hitchmap import calibrate_on_sim

        if self.hitch_map is None:
            self.hitch_map = calibrate_on_sim(self.config, self.spec)
        lk = self.config.linkage
        src = self.source
        # the stream and its guard on the simulated tractor's own time: its ECU counts its timeout in it
        self.commander = cmd = HitchCommander(
            can.Bus(interface="tlog_udp", channel=channel),
            pct_for_alpha=self.hitch_map.pct_for_alpha,
            alpha_for_volts=alpha_for_volts_of(self.config.valve.lower_v, lk.alpha_min_deg, lk.alpha_max_deg),
            timeout_ms=self.config.valve.watchdog_ms,
            clock=lambda: int(src.sim_t_ns),
            realtime_priority=self.config.isobus.realtime_priority,
        )
        self.valve_output = on_valve(cmd, lambda: self.valve)

    def finished(self) -> bool:
        """The simulated tractor has ended (a CAN source beside it never does)."""
        return self.nodes[0].finished.is_set() if self.nodes else True

    def __enter__(self) -> LiveSim:
        super().__enter__()
        return self

    def start(self) -> None:
        self.source.start_clock()
        super().start()
        if self.commander is not None:
            threading.Thread(target=self.commander.start, name="tlog-isobus-start", daemon=True).start()

    @property
    def sensors(self) -> SensorNode | None:
        """The simulated tractor's sensor node."""
        return self.nodes[0] if self.nodes else None

    @property
    def sim_t_ns(self) -> int:
        """Simulated time: the last tick the simulated tractor delivered."""
        return self.source.sim_t_ns

    @property
    def fell_behind(self) -> int:
        """Times the simulated tractor could not hold its speed (and gave up catching up)."""
        return self.source.fell_behind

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
            faults_raised=[f"{e.t_ns / 1e9:.2f}s {e.channel}: {e.text}" for e in (c.faults_raised if c else [])],
            rejected=dict(c.rejected) if c else {},
            figures=self.source.stats.as_dict(),
            error=repr(self.sensors.error) if self.sensors.error else "",
            faults=c.event_counts["fault_raised"] if c else 0,
        )
