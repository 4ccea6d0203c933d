"""ISOBUS / J1939 on a CAN bus through python-can: any python-can interface
by name (``socketcan`` on a tractor, ``virtual`` or ``udp_multicast`` in
tests). Every frame is published raw on ``tlog/<t>/can/frames`` and every
parameter group tlog's DBC decodes on ``tlog/<t>/can/<NAME>`` (hitch position
and draft, wheel- and ground-based speed, engine speed, fuel rate), values
flagged where the sender sent J1939's error or not-available codes.

These are published beside the chains, not into them: tlog's slip and depth
come from the linkage sensors and wheel encoders. Options: ``interface``
(default socketcan), ``channel`` (default can0), ``bitrate`` (default 250000),
``source_addresses`` (comma-separated, decimal or 0x.., default all).
"""

from __future__ import annotations

from typing import Any

from logger.clock import Clock, UtcClock
from logger.sources import Source, SourceError
from processing.config import Config
from processing.simrig import RawBlock


def _addresses(text: str | list[int] | None) -> frozenset[int] | None:
    if text is None or text == "":
        return None
    if isinstance(text, list):
        return frozenset(int(x) for x in text)
    return frozenset(int(x, 0) for x in str(text).split(",") if x.strip())


class CanSource(Source):
    """A python-can bus; J1939 decoded with ``schemas/can/j1939_tractor.dbc``."""

    name = "can"

    def __init__(
        self,
        config: Config,
        interface: str = "socketcan",
        channel: str = "can0",
        bitrate: int = 250000,
        source_addresses: str | list[int] | None = None,
        clock: Clock | None = None,
        **options: Any,
    ) -> None:
        super().__init__(config, interface=interface, channel=channel, **options)
        if options:
            raise SourceError(f"source 'can': unknown option(s) {', '.join(sorted(options))}")
        try:
            import can
        except ImportError as exc:  # pragma: no cover - a dependency
            raise SourceError(f"source 'can' needs python-can: {exc}") from None
        from logger.cli_inputs import j1939_decoder

        try:
            self.bus = can.Bus(interface=interface, channel=channel, bitrate=int(bitrate))
        except (can.CanError, OSError, ValueError, ImportError) as exc:
            raise SourceError(f"CAN interface {interface!r} channel {channel!r} cannot be opened: {exc}") from None
        self.decoder = j1939_decoder(_addresses(source_addresses))
        self.clock = clock or UtcClock()
        self.channel = channel
        self.frames = 0
        self._out: list[tuple[str, str, bytes]] = []

    def read(self, timeout_s: float | None = None) -> list[RawBlock]:
        import schemas
        from logger.cli_inputs import decoded_msg, frame_msg

        msg = self.bus.recv(0.1 if timeout_s is None else timeout_s)
        while msg is not None:
            if not msg.is_error_frame and not msg.is_remote_frame:
                self.frames += 1
                t = self.clock.now_ns()
                fm = frame_msg(t, msg.arbitration_id, msg.is_extended_id, bytes(msg.data), self.channel)
                self._out.append(("can/frames", "tlog.v1.CanFrame", schemas.encode(fm)))
                d = self.decoder.decode(t, msg.arbitration_id, bytes(msg.data), msg.is_extended_id)
                if d is not None:
                    self._out.append((f"can/{d.name}", "tlog.v1.J1939Message", schemas.encode(decoded_msg(d))))
            msg = self.bus.recv(0)
        return []

    def messages(self) -> list[tuple[str, str, bytes]]:
        out, self._out = self._out, []
        return out

    @property
    def chains(self) -> list[str]:
        return []

    def close(self) -> None:
        self.bus.shutdown()

    @classmethod
    def usable(cls) -> tuple[bool, str]:
        import os

        nets = (
            sorted(n for n in os.listdir("/sys/class/net") if n.startswith(("can", "vcan")))
            if os.path.isdir("/sys/class/net")
            else []
        )
        return True, f"CAN interfaces here: {', '.join(nets) or 'none (virtual and udp_multicast always work)'}"
