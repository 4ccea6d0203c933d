"""Zenoh on the tractor: sessions, key expressions and the quality of service per key.

tlog runs Zenoh embedded: a peer session, multicast scouting off, listening
on or connecting to the endpoints given (loopback by default). No router is
needed; one can be named with ``connect``.

Quality of service:

| keys | reliability | congestion control | priority |
| --- | --- | --- | --- |
| sensor chains ``tlog/<t>/<chain>/data`` | reliable | block | data high |
| valve command ``tlog/<t>/control/valve`` | reliable | block | real time |
| control requests ``tlog/<t>/control/request`` | reliable | block | interactive high |
| derived state, events | reliable | block | data |

Blocking rather than dropping means a congested link slows the publisher
instead of losing a sample silently. There is no queue between a source and
its publishers: a sensor node's thread reads a block and puts it, so a
blocked put holds that source's reads (and its hardware buffers: a serial
port's, a CAN socket's). The one bounded queue is the recorder's
(``RecorderNode``: a FIFO of ``capacity`` samples that makes Zenoh wait when
full). Control requests go out through :func:`request_publisher`.

The valve command is not ``express``: an express put is written to the
socket on its own, at once, which cost every process on the bus more CPU per
command (``tlog record --speed 20``: 0.105-0.108 CPU s per simulated s
against 0.085-0.097 without, in alternating runs) and did not make the
command come sooner (``benchmarks/live_loop.py``: p50 and p99 no lower,
alternating runs): Zenoh sends a lone message at once anyway and batches only
what queues behind a busy link, where the priority puts the command first.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field

import zenoh

CHAIN_DATA = "data"


@dataclass(frozen=True)
class BusConfig:
    """Where the session listens and what it connects to."""

    listen: tuple[str, ...] = ()
    connect: tuple[str, ...] = ()
    mode: str = "peer"
    multicast_scouting: bool = False
    extra: dict[str, str] = field(default_factory=dict)


def zenoh_config(bc: BusConfig) -> zenoh.Config:
    c = zenoh.Config()
    c.insert_json5("mode", json.dumps(bc.mode))
    c.insert_json5("scouting/multicast/enabled", json.dumps(bc.multicast_scouting))
    c.insert_json5("listen/endpoints", json.dumps(list(bc.listen)))
    c.insert_json5("connect/endpoints", json.dumps(list(bc.connect)))
    for k, v in bc.extra.items():
        c.insert_json5(k, v)
    return c


def open_session(bc: BusConfig) -> zenoh.Session:
    """A Zenoh session as configured (raises zenoh.ZError with Zenoh's reason)."""
    return zenoh.open(zenoh_config(bc))


def chain_key(tractor: str, chain: str) -> str:
    return f"tlog/{tractor}/{chain}/{CHAIN_DATA}"


def valve_key(tractor: str) -> str:
    return f"tlog/{tractor}/control/valve"


def request_key(tractor: str) -> str:
    return f"tlog/{tractor}/control/request"


def derived_key(tractor: str) -> str:
    return f"tlog/{tractor}/derived/state"


def event_key(tractor: str, origin: str) -> str:
    return f"tlog/{tractor}/event/{origin}"


def all_keys(tractor: str) -> str:
    return f"tlog/{tractor}/**"


def chain_data_keys(tractor: str) -> str:
    """Every chain's blocks of a tractor (``tlog/<t>/<chain>/data``)."""
    return f"tlog/{tractor}/*/data"


def _publisher(session: zenoh.Session, key: str, priority: zenoh.Priority) -> zenoh.Publisher:
    # reliable and blocking on every key: a congested link slows the publisher, it never drops silently
    return session.declare_publisher(
        key,
        congestion_control=zenoh.CongestionControl.BLOCK,
        reliability=zenoh.Reliability.RELIABLE,
        priority=priority,
    )


def sensor_publisher(session: zenoh.Session, key: str) -> zenoh.Publisher:
    """A sensor chain's publisher (data high priority)."""
    return _publisher(session, key, zenoh.Priority.DATA_HIGH)


def control_publisher(session: zenoh.Session, key: str) -> zenoh.Publisher:
    """The valve command's publisher (real time priority, ahead of everything else)."""
    return _publisher(session, key, zenoh.Priority.REAL_TIME)


def data_publisher(session: zenoh.Session, key: str) -> zenoh.Publisher:
    """Derived state and events."""
    return _publisher(session, key, zenoh.Priority.DATA)


def request_publisher(session: zenoh.Session, key: str) -> zenoh.Publisher:
    """Operator control requests (work mode, set depth, on/off): reliable,
    blocking, interactive high priority, ahead of the data but behind the valve."""
    return _publisher(session, key, zenoh.Priority.INTERACTIVE_HIGH)
