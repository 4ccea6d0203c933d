"""The valve's watchdog: the linkage handed back to the tractor's hitch
control when valve commands stop, taken again only once the controller is
back and the operator re-enables it (the state machine on its own clock,
and the node on Zenoh; the killed-controller case with real processes is in
test_node_kills.py)."""

from __future__ import annotations

import threading
import time

import schemas
from logger.runtime import bus
from logger.runtime.clock import ManualClock
from logger.runtime.nodes import put_request
from logger.runtime.valve import ENGAGED, FALLBACK, WAITING, ValveGuard, ValveNode
from schemas import pb

MS = 1_000_000


def _until(cond, timeout: float = 3.0) -> bool:  # type: ignore[no-untyped-def]
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if cond():
            return True
        time.sleep(0.005)
    return False


def test_guard_falls_back_after_the_timeout_and_needs_the_controller_and_the_operator() -> None:
    g = ValveGuard(200 * MS)
    assert g.state == WAITING and not g.tick(10_000 * MS)  # not armed before the first command
    t = 0
    for _ in range(10):
        t += 10 * MS
        assert g.command(t)
        assert not g.tick(t + 5 * MS)
    assert g.state == ENGAGED and not g.tick(t + 200 * MS)
    assert g.tick(t + 201 * MS) and g.state == FALLBACK and g.fallbacks == 1
    assert g.enable(t + 300 * MS) == "refused"  # no commands: the controller is not back
    t += 2_000 * MS
    for _ in range(5):  # the controller back: its commands are not applied
        t += 10 * MS
        assert not g.command(t)
    assert g.ignored == 5 and g.state == FALLBACK
    assert g.enable(t + 300 * MS) == "refused"  # the commands stopped again before the enable
    t += 300 * MS
    for _ in range(3):
        t += 10 * MS
        g.command(t)
    assert g.enable(t + 5 * MS) == "engaged" and g.state == ENGAGED and g.command(t + 10 * MS)
    assert g.enable(t + 20 * MS) == ""  # engaged already: nothing to do


def test_node_hands_back_raises_the_event_and_waits_for_the_operator() -> None:
    s = bus.open_session(bus.BusConfig())
    clock = ManualClock(0)
    applied: list[tuple[float, bool]] = []
    handed = threading.Event()
    events: list[pb.Event] = []
    sub = s.declare_subscriber(bus.event_key("vt", "valve"), lambda x: events.append(
        schemas.decode(pb.Event, x.payload.to_bytes())))  # fmt: skip
    node = ValveNode(s, "vt", lambda v, a, _t: applied.append((v, a)), handed.set, watchdog_ms=200.0, clock=clock)
    pub = bus.control_publisher(s, bus.valve_key("vt"))
    try:
        time.sleep(0.2)
        for i in range(5):
            clock.advance(10 * MS)
            pub.put(schemas.encode(pb.ValveCommand(seq=i, t_ns=i * 10 * MS, command_v=5.0, active=True)))
            assert _until(lambda i=i: len(applied) == i + 1)
        assert len(applied) == 5 and node.state == ENGAGED
        clock.advance(250 * MS)  # the controller went quiet
        assert handed.wait(2) and node.state == FALLBACK
        assert _until(lambda: events)
        assert events[0].kind == pb.VALVE_FALLBACK and events[0].t_ns == 40 * MS  # the last command's time
        for i in range(5, 10):
            clock.advance(10 * MS)
            pub.put(schemas.encode(pb.ValveCommand(seq=i, t_ns=i * 10 * MS, command_v=6.0, active=True)))
            assert _until(lambda i=i: node.received == i + 1)
        time.sleep(0.05)
        assert len(applied) == 5  # not taken while handed back
        put_request(s, "vt", enabled=True, origin="operator")
        assert _until(lambda: node.state == ENGAGED)
        clock.advance(10 * MS)
        pub.put(schemas.encode(pb.ValveCommand(seq=10, t_ns=100 * MS, command_v=6.5, active=True)))
        assert _until(lambda: len(applied) == 6) and applied[-1] == (6.5, True)
        assert _until(lambda: len(events) >= 2)
        assert events[1].kind == pb.VALVE_ENGAGED and "5 command(s) not applied" in events[1].text
    finally:
        node.close()
        sub.undeclare()
        s.close()
