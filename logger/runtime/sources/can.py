"""ISOBUS / J1939 on a CAN bus through python-can: any python-can interface
by name (``socketcan`` on a tractor; ``virtual`` in one process, tlog's own
``tlog_udp`` across processes, in tests and the simulated tractor's bus).
Every frame is published raw on ``tlog/<t>/can/frames`` and every
parameter group tlog's DBC decodes on ``tlog/<t>/can/<NAME>`` (hitch status,
wheel- and ground-based speed, machine selected speed, tractor facilities,
hitch and PTO commands, engine speed, fuel rate), values flagged where the
sender sent J1939's error, not-available or reserved codes.

Options: ``interface`` (default socketcan), ``channel`` (default can0),
``bitrate`` (default 250000), ``source_addresses`` (comma-separated, decimal
or 0x.., default all), and ``map``: tlog channels fed from J1939 signals,
``{FUEL = "LFE.EngFuelRate", SOG = "GBSD.GroundBasedMachineSpeed", FOS =
"WBSD.WheelBasedMachineSpeed", ...}``. A chain comes from one source, so a
chain is fed from CAN only when every configured channel of it is mapped: the
fuel chain from the fuel rate; the encoders chain from ground-based speed
(SOG) and wheel-based speed (the four wheels, converted to rad/s by each
axle's static radius), which makes tlog's slip the J1939 wheel-based against
ground-based speed. A mapped chain sends a one-sample block whenever its
first channel's group arrives, with the newest value of the others (flagged
missing until one has come). The signal's unit must be the channel's (or m/s
for a rad/s wheel channel). Hitch position and draft are recorded as J1939
groups; tlog's linkage chains come from its own instrumented linkage.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from logger.runtime.clock import Clock, UtcClock
from logger.runtime.sources import Source, SourceError
from processing.blocks import ChainBlock, ChannelData, RawBlock, chain_channels
from processing.config import CHANNELS, Config
from processing.validity import MISSING, OUT_OF_RANGE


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
        map: dict[str, str] | None = None,  # the option is called map: [inputs.can.map]
        **options: Any,
    ) -> None:
        super().__init__(config, interface=interface, channel=channel, **options)
        if options:
            raise SourceError(f"source 'can': unknown option(s) {', '.join(sorted(options))}")
        try:
            import can
        except ImportError as exc:  # pragma: no cover - a dependency
            raise SourceError(f"source 'can' needs python-can: {exc}") from None
        from schemas.codec import j1939_decoder

        try:
            self.bus = can.Bus(interface=interface, channel=channel, bitrate=int(bitrate))
        except (can.CanError, OSError, ValueError, ImportError) as exc:
            raise SourceError(f"CAN interface {interface!r} channel {channel!r} cannot be opened: {exc}") from None
        self.decoder = j1939_decoder(_addresses(source_addresses))
        self.clock = clock or UtcClock()
        self.channel = channel
        self.frames = 0
        self._out: list[tuple[str, str, bytes]] = []
        self._map = self._check_map(map or {})
        #: newest (value, raw, flags, scale, offset) per "GROUP.Signal"
        self._latest: dict[str, tuple[float, int, int, float, float]] = {}
        self._seq: dict[str, int] = {}
        self._last_t: dict[str, int] = {}

    def _check_map(self, m: dict[str, str]) -> dict[str, list[tuple[str, str, str, float]]]:
        """chain -> [(channel, group, signal, divisor)], every chain whole."""
        db = {msg.name: {s.name: s for s in msg.signals} for msg in self.decoder.database.messages}
        out: dict[str, list[tuple[str, str, str, float]]] = {}
        for ch, ref in m.items():
            if ch not in CHANNELS or not self.config.has(ch):
                raise SourceError(f"source 'can': map.{ch}: no such channel in the configuration")
            group, _, sig = str(ref).partition(".")
            if group not in db or sig not in db[group]:
                raise SourceError(f"source 'can': map.{ch} = {ref!r}: no such signal in the DBC")
            unit, sunit = self.config.cal(ch).unit, db[group][sig].unit or ""
            div = 1.0
            if unit == "rad/s" and sunit == "m/s":
                t = self.config.tractor
                div = (t.front_static_radius_mm if ch.startswith("F") else t.rear_static_radius_mm) / 1000.0
            elif unit != sunit:
                raise SourceError(f"source 'can': map.{ch}: {ref} is in {sunit!r}, {ch} in {unit!r}")
            out.setdefault(CHANNELS[ch], []).append((ch, group, sig, div))
        for chain, chs in out.items():
            missing = set(chain_channels(self.config, chain)) - {c for c, *_ in chs}
            if missing:
                raise SourceError(
                    f"source 'can': chain {chain!r} needs all its channels mapped; "
                    f"{', '.join(sorted(missing))} are not (a chain comes from one source)"
                )
            order = chain_channels(self.config, chain)
            chs.sort(key=lambda x: order.index(x[0]))
        return out

    def _mapped(self, d: Any, t: int) -> None:
        """Feed a decoded group into the mapped chains; emit the chains it drives."""
        import schemas
        from schemas.codec import encode_block

        for s in d.signals.values():
            sig = self.decoder.database.get_message_by_name(d.name).get_signal_by_name(s.name)
            self._latest[f"{d.name}.{s.name}"] = (s.value, s.raw, s.flags, sig.scale, sig.offset)
        for chain, chs in self._map.items():
            if chs[0][1] != d.name:
                continue
            period = t - self._last_t.get(chain, t - 100_000_000) or 100_000_000
            self._last_t[chain] = t
            b = ChainBlock(chain, self._seq.get(chain, 0), t, period, 1, "can")
            self._seq[chain] = b.seq + 1
            for ch, group, sig, div in chs:
                v, raw, fl, scale, offset = self._latest.get(f"{group}.{sig}", (math.nan, 0, MISSING, 1.0, 0.0))
                sc = self.config.sensors[ch]
                value = v / div
                if not fl and not sc.valid_min <= value <= sc.valid_max:
                    fl |= OUT_OF_RANGE
                b.channels[ch] = ChannelData(
                    ch,
                    self.config.cal(ch).unit,
                    "j1939",
                    scale,
                    offset,
                    np.array([raw], dtype=np.int64),
                    np.array([value]),
                    np.array([fl], dtype=np.uint32),
                )
            self._out.append(
                (f"{chain}/data", schemas.CHAIN_TYPES[chain].DESCRIPTOR.full_name, encode_block(b))
            )

    def read(self, timeout_s: float | None = None) -> list[RawBlock]:
        import schemas
        from schemas.codec import decoded_msg, frame_msg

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
                    if self._map:
                        self._mapped(d, t)
            msg = self.bus.recv(0)
        return []

    def messages(self) -> list[tuple[str, str, bytes]]:
        out, self._out = self._out, []
        return out

    @property
    def chains(self) -> list[str]:
        return list(self._map)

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
        none = "none (virtual, and tlog_udp across processes, always work)"
        return True, f"CAN interfaces here: {', '.join(nets) or none}"
