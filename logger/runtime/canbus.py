"""A python-can bus across processes on one machine: CAN frames as UDP
multicast datagrams on the loopback interface (python-can interface name
``tlog_udp``, registered under python-can's ``can.interface`` entry points).

Why not python-can's own: its ``udp_multicast`` interface hands a bus its
own frames back (python-can 4.6.1, checked here: a frame sent is received by
the same bus, and ``receive_own_messages=True`` is refused as not
implemented), so an address claim would hear itself as a contender; it also
needs msgpack, which tlog's lock does not carry. SocketCAN's ``vcan`` needs a
kernel module this kind of host (a container) often lacks. This bus has the same
shape (every bus on a channel sees every frame but its own) and a fixed
24-byte datagram: sender token (8), arbitration id (4), flags (1: bit 0
extended, bit 1 remote, bit 2 error), dlc (1), padding (2), data (8). Each
datagram is one frame, as on CAN; the channel is ``GROUP:PORT``.
"""

from __future__ import annotations

import os
import select
import socket
import struct
import time
from typing import Any

import can

DEFAULT_CHANNEL = "239.74.163.27:43127"
_FMT = struct.Struct("<8sIBB2x8s")


def _parse(channel: str | int | None) -> tuple[str, int]:
    text = str(channel or DEFAULT_CHANNEL)
    group, _, port = text.rpartition(":")
    if not group:
        group, port = text, DEFAULT_CHANNEL.rpartition(":")[2]
    return group, int(port)


class LoopbackBus(can.BusABC):
    """CAN over UDP multicast on 127.0.0.1 (``interface="tlog_udp"``)."""

    def __init__(self, channel: str | int | None = None, receive_own_messages: bool = False, **kwargs: Any) -> None:
        super().__init__(channel=channel if channel is not None else DEFAULT_CHANNEL, **kwargs)
        self.channel_info = f"tlog_udp {channel or DEFAULT_CHANNEL}"
        self._group, self._port = _parse(channel)
        self._own = receive_own_messages
        self._token = os.urandom(8)
        rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM, socket.IPPROTO_UDP)
        rx.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        rx.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEPORT, 1)
        rx.bind((self._group, self._port))
        rx.setsockopt(
            socket.IPPROTO_IP,
            socket.IP_ADD_MEMBERSHIP,
            socket.inet_aton(self._group) + socket.inet_aton("127.0.0.1"),
        )
        rx.setblocking(False)
        tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM, socket.IPPROTO_UDP)
        tx.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_IF, socket.inet_aton("127.0.0.1"))
        tx.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_LOOP, 1)
        tx.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_TTL, 0)
        self._rx, self._tx = rx, tx
        self.bad_datagrams = 0  #: datagrams of another size or form: counted, dropped

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        flags = (1 if msg.is_extended_id else 0) | (2 if msg.is_remote_frame else 0) | (4 if msg.is_error_frame else 0)
        data = bytes(msg.data)[:8]
        self._tx.sendto(
            _FMT.pack(self._token, msg.arbitration_id, flags, len(data), data.ljust(8, b"\0")),
            (self._group, self._port),
        )

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        deadline = None if timeout is None else time.monotonic() + timeout
        while True:
            try:
                raw = self._rx.recv(64)
            except BlockingIOError:
                left = None if deadline is None else deadline - time.monotonic()
                if left is not None and left <= 0:
                    return None, False
                select.select([self._rx], [], [], left)
                continue
            if len(raw) != _FMT.size:
                self.bad_datagrams += 1
                continue
            token, cid, flags, dlc, data = _FMT.unpack(raw)
            if token == self._token and not self._own:
                continue
            if dlc > 8:
                self.bad_datagrams += 1
                continue
            return (
                can.Message(
                    timestamp=time.time(),
                    arbitration_id=cid,
                    is_extended_id=bool(flags & 1),
                    is_remote_frame=bool(flags & 2),
                    is_error_frame=bool(flags & 4),
                    dlc=dlc,
                    data=data[:dlc],
                    channel=self.channel_info,
                    is_rx=True,
                ),
                False,
            )

    def fileno(self) -> int:
        return self._rx.fileno()

    def shutdown(self) -> None:
        super().shutdown()
        self._rx.close()
        self._tx.close()
