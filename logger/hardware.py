"""The live loop on real inputs: each hardware source in a sensor node of its
own (its own thread, publishers for the chains it delivers, its other
messages as they are), the controller, one Zenoh session."""

from __future__ import annotations

from types import TracebackType
from typing import Any

import zenoh

from logger import bus
from logger.nodes import ControllerNode, SensorNode
from logger.sources import Source, SourceError, open_source
from processing.config import Config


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


class HardwareLive:
    """Sensor nodes for ``sources`` and the controller on one session."""

    def __init__(
        self, config: Config, sources: list[Source], bus_config: bus.BusConfig, tractor: str, controller: bool = True
    ) -> None:
        self.config = config
        self.sources = sources
        self.bus_config = bus_config
        self.tractor = tractor
        self.want_controller = controller
        self.sessions: list[zenoh.Session] = []
        self.nodes: list[SensorNode] = []
        self.controller: ControllerNode | None = None

    def __enter__(self) -> HardwareLive:
        s = bus.open_session(self.bus_config)
        self.sessions.append(s)
        if self.want_controller and any(src.chains for src in self.sources):
            self.controller = ControllerNode(s, self.config, self.tractor)
        self.nodes = [SensorNode(s, src, self.config, self.tractor) for src in self.sources]
        return self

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
        if self.controller is not None:
            self.controller.close()
        for src in self.sources:
            src.close()
        for s in self.sessions:
            s.close()
