"""The office's Zenoh router, run in a tlog process (``tlog node router``).

The Python package runs a real Zenoh router (``mode: "router"``); it cannot
load Zenoh's plug-ins (REST, storages), which the fleet does not need: the
office node is a client of this router like every other program. See
:mod:`logger.fleet.config` for the users file and the access-control rules.
"""

from __future__ import annotations

import logging
import tempfile
from pathlib import Path
from types import TracebackType

import zenoh

from logger.fleet.config import FleetError, RouterOptions, router_bus, tractor_router_bus
from logger.runtime import bus

log = logging.getLogger("tlog.fleet.router")


class FleetRouter:
    """The router as a context manager: open on enter, closed on exit."""

    def __init__(self, options: RouterOptions) -> None:
        self.options = options
        self._private: tempfile.TemporaryDirectory[str] | None = None
        if options.tractor is not None:
            self._private = tempfile.TemporaryDirectory(prefix="tlog-router-")
            self.bus_config = tractor_router_bus(options, Path(self._private.name) / "users.txt")
        else:
            self.bus_config = router_bus(options)  # checks the files before anything listens
        self.session: zenoh.Session | None = None

    def open(self) -> FleetRouter:
        try:
            self.session = bus.open_session(self.bus_config)
        except zenoh.ZError as exc:
            raise FleetError(f"cannot start the router on {', '.join(self.options.listen)}: {exc}") from None
        log.info("router %s listening on %s", self.session.zid(), ", ".join(self.options.listen))
        return self

    @property
    def zid(self) -> str:
        return str(self.session.zid()) if self.session is not None else ""

    def links(self) -> int:
        """Transports open to the router now (tractors, office programs)."""
        if self.session is None:
            return 0
        info = self.session.info
        return len(list(info.routers_zid())) + len(list(info.peers_zid()))

    def close(self) -> None:
        if self.session is not None:
            self.session.close()
            self.session = None
        if self._private is not None:
            self._private.cleanup()
            self._private = None

    def __enter__(self) -> FleetRouter:
        return self.open()

    def __exit__(self, et: type[BaseException] | None, ev: BaseException | None, tb: TracebackType | None) -> None:
        self.close()
