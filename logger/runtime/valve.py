"""The valve side: the node that takes tlog's valve commands to the linkage
valve, and its watchdog.

When valve commands stop arriving for longer than the watchdog's time
(``[valve] watchdog_ms``, 200 ms by default: a crashed controller, a lost
bus) the valve side hands the linkage back to the tractor's own hitch
control and raises ``VALVE_FALLBACK`` on ``tlog/<t>/event/valve``. It takes
tlog's commands again only once the controller is back (commands arriving
again) *and* the operator re-enables it: a control request with
``enabled: true`` (the display's ``c`` key) while commands arrive; then
``VALVE_ENGAGED``. An enable while no commands arrive is refused
(``REJECTED_INPUT``). The watchdog is armed by the first command: before
it, nothing drives the valve and nothing has to be handed back.

Time is the node's clock (injectable): the wall clock for hardware and for
a valve node of its own; the simulated time when the valve shares the
simulated tractor's process, so that a pause of that process is not taken
for a dead controller. A valve event's time is on the controller's sample
clock (the last command's time, and the command's it took back).
"""

from __future__ import annotations

import contextlib
import logging
import threading
import time
from collections.abc import Callable
from typing import Any

import zenoh

import schemas
from logger.runtime import bus
from logger.runtime.clock import Clock, WallClock
from schemas import pb

log = logging.getLogger("tlog.valve")

WAITING, ENGAGED, FALLBACK = "waiting", "engaged", "fallback"
#: commands since the fallback, within the watchdog's time, that make the controller "back"
BACK_AFTER = 3


class ValveGuard:
    """The watchdog's state machine, on times (ns) of one clock; no I/O.

    ``command`` says whether to apply a command, ``tick`` whether the
    watchdog just fired, ``enable`` what the operator's enable did."""

    def __init__(self, timeout_ns: int = 200_000_000, engaged: bool = True) -> None:
        self.timeout_ns = timeout_ns
        self.state = WAITING if engaged else FALLBACK
        self.last_ns: int | None = None
        self.since_fallback = 0  #: commands received since the fallback
        self.ignored = 0  #: commands not applied since the fallback
        self.fallbacks = 0

    def command(self, now_ns: int) -> bool:
        """A command arrived at ``now_ns``: True when it goes to the valve."""
        fresh = self.last_ns is not None and now_ns - self.last_ns <= self.timeout_ns
        self.last_ns = now_ns
        if self.state == WAITING:
            self.state = ENGAGED
        if self.state == ENGAGED:
            return True
        self.since_fallback = self.since_fallback + 1 if fresh or not self.since_fallback else 1
        self.ignored += 1
        return False

    def tick(self, now_ns: int) -> bool:
        """True when the watchdog fires now (engaged, and no command for ``timeout_ns``)."""
        if self.state == ENGAGED and self.last_ns is not None and now_ns - self.last_ns > self.timeout_ns:
            self.state = FALLBACK
            self.since_fallback = self.ignored = 0
            self.fallbacks += 1
            return True
        return False

    def fallback(self) -> bool:
        """Handed back from outside the watchdog (the tractor took the hitch): True when it moved to fallback now."""
        if self.state == FALLBACK:
            return False
        self.state = FALLBACK
        self.since_fallback = self.ignored = 0
        self.fallbacks += 1
        return True

    def controller_back(self, now_ns: int) -> bool:
        """Commands arrive again: ``BACK_AFTER`` of them since the fallback, the last within the watchdog's time."""
        return (
            self.last_ns is not None and now_ns - self.last_ns <= self.timeout_ns and self.since_fallback >= BACK_AFTER
        )

    def enable(self, now_ns: int) -> str:
        """The operator's enable: ``engaged``, ``refused`` (no commands) or ``""`` (nothing to do)."""
        if self.state != FALLBACK:
            return ""
        if not self.controller_back(now_ns):
            return "refused"
        self.state = ENGAGED
        return "engaged"


class ValveNode:
    """Takes tlog's valve commands to the valve through ``apply(volts,
    active, t_ns)`` (the simulated tractor's valve, or a node's output; ``t_ns``
    the sample time the command was made at), with the
    watchdog of the module docstring; ``handback()`` gives the linkage to
    the tractor's own hitch control. ``engaged=False`` starts handed back
    (a valve node restarted mid-session waits for the operator)."""

    def __init__(
        self,
        session: zenoh.Session,
        tractor: str,
        apply: Callable[[float, bool, int], None],
        handback: Callable[[], None] | None = None,
        watchdog_ms: float = 200.0,
        engaged: bool = True,
        clock: Clock | None = None,
    ) -> None:
        self.apply = apply
        self.handback = handback
        self.tractor = tractor
        self.clock = clock or WallClock()
        self.guard = ValveGuard(int(watchdog_ms * 1e6), engaged)
        self.received = 0
        self.rejected = 0
        self.applied = 0
        self.last: pb.ValveCommand | None = None
        self.latency_probe: Callable[[pb.ValveCommand, int], None] | None = None
        self.events: list[pb.Event] = []
        self._event_seq = 0
        self._lock = threading.Lock()
        self._closed = False
        self._event_pub = bus.data_publisher(session, bus.event_key(tractor, "valve"))
        # a direct callback: in the simulated tractor's process the command reaches its valve in the thread that
        # made it (before the simulator moves on), as a hardware valve would have it at once
        self._sub = session.declare_subscriber(
            bus.valve_key(tractor), zenoh.handlers.Callback(self._on, indirect=False)
        )
        self._req = session.declare_subscriber(bus.request_key(tractor), self._on_request)
        self._stop = threading.Event()
        self._period_s = max(0.002, watchdog_ms / 4000.0)
        self._thread = threading.Thread(target=self._watch, name="tlog-valve-watchdog", daemon=True)
        self._thread.start()
        if not engaged and handback is not None:
            handback()

    @property
    def state(self) -> str:
        return self.guard.state

    def _on(self, sample: zenoh.Sample) -> None:
        t = time.perf_counter_ns()
        try:
            cmd = schemas.decode(pb.ValveCommand, sample.payload.to_bytes())
        except schemas.DecodeError:
            self.rejected += 1
            return
        with self._lock:
            if self._closed:
                return
            self.received += 1
            self.last = cmd
            go = self.guard.command(self.clock.now_ns())
            if go:
                self.applied += 1
        if self.latency_probe is not None:
            self.latency_probe(cmd, t)
        if go:
            self.apply(cmd.command_v, cmd.active, cmd.t_ns)

    def _on_request(self, sample: zenoh.Sample) -> None:
        try:
            req = schemas.decode(pb.ControlRequest, sample.payload.to_bytes())
        except schemas.DecodeError:
            return  # the controller reports a malformed request
        if not (req.HasField("enabled") and req.enabled):
            return
        with self._lock:
            ignored = self.guard.ignored
            what = self.guard.enable(self.clock.now_ns())
        t = self.last.t_ns if self.last is not None else 0
        if what == "engaged":
            self._event(pb.VALVE_ENGAGED, t, f"tlog's commands drive the linkage again ({req.origin or 'operator'} "
                        f"re-enabled; {ignored} command(s) not applied while handed back)")  # fmt: skip
        elif what == "refused":
            self._event(pb.REJECTED_INPUT, t, "re-enable refused: no valve commands from the controller; "
                        "the tractor's hitch control keeps the linkage")  # fmt: skip

    def _watch(self) -> None:
        while not self._stop.wait(self._period_s):
            with self._lock:
                if self._closed:
                    return
                fired = self.guard.tick(self.clock.now_ns())
                last = self.last
            if fired:
                if self.handback is not None:
                    try:
                        self.handback()
                    except Exception:  # the event still goes out
                        log.exception("valve: handing back failed")
                ms = self.guard.timeout_ns / 1e6
                self._event(
                    pb.VALVE_FALLBACK,
                    last.t_ns if last is not None else 0,
                    f"no valve command for {ms:.0f} ms: linkage handed back to the tractor's hitch control; "
                    "tlog's commands are taken again once the controller is back and the operator re-enables",
                )

    def fallback(self, reason: str) -> bool:
        """The linkage was handed back elsewhere (the tractor's hitch command
        stopped): the guard in fallback, so that only the operator's re-enable
        lets commands through again, and a ``VALVE_FALLBACK`` event with
        ``reason``. True when the guard moved now (False: it already was)."""
        with self._lock:
            moved = self.guard.fallback()
            last = self.last
        self._event(pb.VALVE_FALLBACK, last.t_ns if last is not None else 0, reason)
        return moved

    def report(self, kind: int, text: str) -> None:
        """An event of the valve side (``pb.EventKind``) at the last command's sample time."""
        last = self.last
        self._event(kind, last.t_ns if last is not None else 0, text)

    def _event(self, kind: int, t_ns: int, text: str) -> None:
        e = pb.Event(tractor=self.tractor, seq=self._event_seq, t_ns=t_ns, kind=kind, channel="VALVE", text=text)  # type: ignore[arg-type]
        self._event_seq += 1
        self.events = [*self.events[-63:], e]
        log.warning("valve: %s", text)
        with contextlib.suppress(Exception):  # the session closing at the end
            self._event_pub.put(schemas.encode(e))

    def close(self) -> None:
        with self._lock:
            if self._closed:
                return
            self._closed = True
        self._stop.set()
        if self._thread is not threading.current_thread():
            self._thread.join(2)
        for x in (self._sub, self._req, self._event_pub):
            with contextlib.suppress(Exception):
                x.undeclare()


def describe(node: Any) -> str:
    """One line of a valve node's counts."""
    return (
        f"valve: {node.received} commands, {node.applied} applied, state {node.state}, "
        f"{node.guard.fallbacks} fallback(s)"
    )
