"""tlog on the tractor's implement bus (ISO 11783): its own address, and the
rear hitch position command where the tractor offers it.

- **Address claim** (ISO 11783-5): tlog is a working set of its own (a single
  control function, its own working set master). It claims its preferred
  address with its NAME (PGN 60928), answers a request for address claimed,
  defends its address against a claim with a higher NAME, and gives way to a
  lower one: to the next free address of 128-247 when its NAME says it is
  self-configurable, else with a cannot-claim (source 254). It uses the
  address 250 ms after its claim stands. Written here on python-can: every
  message involved is a single 8-byte frame (no transport protocol), and the
  ``can-j1939`` package declares pytest as a runtime dependency.
- **Facilities**: it requests 65033 from the tractor ECU; only when "rear
  hitch position command supported" (byte 4 bit 8) is set does it command.
- **Command** (65090): every 100 ms while engaged, byte 2 the rear hitch
  position (0.4 %/bit, 0 % fully down), every other field 0xFF (not
  commanded: 0x00 would mean fully down). It watches 65093: an exit/reason
  code other than 0 or a limit status "operator limited" (the operator's
  lever), a NACK of 65090, the tractor's status going silent, or tlog's own
  commands stopping (the controller's, as the valve watchdog has it) stops
  the stream and hands the hitch back, with an event. It commands again
  only when the operator re-enables.

The valve side's node takes this in place of the voltage valve: its
``apply(volts, active, t_ns)`` and ``handback()`` (see ``logger.runtime.valve``).
"""

from __future__ import annotations

import logging
import os
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import can

from processing import j1939
from processing.j1939 import make_id

log = logging.getLogger("tlog.isobus")

PGN_ADDRESS_CLAIMED = 60928  # 0xEE00
PGN_REQUEST = 59904  # 0xEA00
PGN_ACK = 59392  # 0xE800
PGN_WORKING_SET_MASTER = 65037  # 0xFE0D
PGN_FACILITIES = 65033
PGN_HITCH_COMMAND = 65090
PGN_HITCH_STATUS = 65093
NULL_ADDRESS = 254
GLOBAL = 255
TRACTOR_ECU = 0xF0
CLAIM_WAIT_S = 0.25  #: ISO 11783-5: an address is used 250 ms after its claim
DYNAMIC = range(128, 248)  #: the addresses a self-configurable CF may take

EXIT_ALL_CLEAR = 0
EXIT_OPERATOR_OVERRIDE = 3
LIMIT_OPERATOR = 1


def _operator(seen: tuple[float, float]) -> bool:
    """A 65093 (exit code, limit status) that names the operator: his override, or his lever limiting."""
    return seen[1] == LIMIT_OPERATOR or seen[0] == EXIT_OPERATOR_OVERRIDE


def parse_id(can_id: int) -> tuple[int, int, int]:
    """(PGN, source, destination) of a 29-bit identifier (:func:`processing.j1939.parse_id`'s)."""
    i = j1939.parse_id(can_id)
    return i.pgn, i.source, i.destination


@dataclass(frozen=True)
class Name:
    """An ISO 11783-5 NAME (64 bits; the lower number wins a contention)."""

    identity: int = 0x2701  #: 21 bits: the unit's serial number (set per unit)
    manufacturer: int = 0  #: 11 bits: no manufacturer code is registered for tlog; set yours
    ecu_instance: int = 0
    function_instance: int = 0
    function: int = 128  #: the first device-class-specific function
    device_class: int = 2  #: tillage
    device_class_instance: int = 0
    industry_group: int = 2  #: agricultural and forestry equipment
    self_configurable: bool = True

    @property
    def value(self) -> int:
        return (
            (self.identity & 0x1FFFFF)
            | (self.manufacturer & 0x7FF) << 21
            | (self.ecu_instance & 7) << 32
            | (self.function_instance & 0x1F) << 35
            | (self.function & 0xFF) << 40
            | (self.device_class & 0x7F) << 49
            | (self.device_class_instance & 0xF) << 56
            | (self.industry_group & 7) << 60
            | int(self.self_configurable) << 63
        )

    def data(self) -> bytes:
        return self.value.to_bytes(8, "little")

    @staticmethod
    def self_configurable_in(value: int) -> bool:
        return bool(value >> 63)


class AddressClaim:
    """The address-claim state machine (ISO 11783-5) on frames; no I/O.

    :meth:`start` and :meth:`on_claim` return the frames to send as
    ``(can_id, data)``; the caller sends them and calls :meth:`tick` with
    the time to learn when the address may be used."""

    def __init__(self, name: Name, preferred: int = 0x80) -> None:
        self.name = name
        self.preferred = preferred
        self.address = NULL_ADDRESS  #: the address it holds (NULL_ADDRESS: none)
        self.taken: dict[int, int] = {}  #: address -> NAME of the other CFs seen
        self.claimed_at: float | None = None
        self.lost = 0  #: contentions lost
        self.defended = 0  #: contentions won (its claim sent again)
        self.cannot_claim = False

    def _claim(self, address: int) -> list[tuple[int, bytes]]:
        self.address = address
        return [(make_id(6, PGN_ADDRESS_CLAIMED, address, GLOBAL), self.name.data())]

    def start(self, now_s: float) -> list[tuple[int, bytes]]:
        """Its first claim (after a request for everyone's claims, to learn the bus)."""
        self.claimed_at = now_s
        req = (make_id(6, PGN_REQUEST, NULL_ADDRESS, GLOBAL), PGN_ADDRESS_CLAIMED.to_bytes(3, "little"))
        return [req, *self._claim(self.preferred)]

    def ready(self, now_s: float) -> bool:
        """It holds an address whose claim has stood 250 ms."""
        return (
            self.address != NULL_ADDRESS
            and self.claimed_at is not None
            and now_s - self.claimed_at >= CLAIM_WAIT_S
        )

    def _free(self) -> int | None:
        for a in [*DYNAMIC[DYNAMIC.index(self.preferred) :], *DYNAMIC] if self.preferred in DYNAMIC else DYNAMIC:
            if a not in self.taken:
                return a
        return None

    def on_claim(self, now_s: float, source: int, name_value: int) -> list[tuple[int, bytes]]:
        """Another CF's address claim (or cannot-claim, source 254)."""
        if source == NULL_ADDRESS:
            return []
        self.taken[source] = name_value
        if source != self.address or self.address == NULL_ADDRESS:
            return []
        if self.name.value < name_value:
            self.defended += 1
            return self._claim(self.address)  # ours is the higher priority: it stays ours
        self.lost += 1
        nxt = self._free() if self.name.self_configurable else None
        if nxt is None:
            self.address = NULL_ADDRESS
            self.cannot_claim = True
            return [(make_id(6, PGN_ADDRESS_CLAIMED, NULL_ADDRESS, GLOBAL), self.name.data())]
        self.claimed_at = now_s
        return self._claim(nxt)

    def on_request(self, destination: int) -> list[tuple[int, bytes]]:
        """A request for address claimed, to everyone or to its address."""
        if destination not in (GLOBAL, self.address):
            return []
        if self.address == NULL_ADDRESS:
            if not self.cannot_claim:
                return []
            return [(make_id(6, PGN_ADDRESS_CLAIMED, NULL_ADDRESS, GLOBAL), self.name.data())]
        return self._claim(self.address)


def set_realtime(priority: int) -> str:
    """The calling thread under SCHED_FIFO at ``priority`` (1-99): "" when done,
    else the reason it was refused (the thread stays in the ordinary scheduler)."""
    if not hasattr(os, "sched_setscheduler"):
        return "realtime priority refused: this system has no sched_setscheduler; the 65090 stream runs unprioritised"
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))  # 0: this thread (Linux)
    except (PermissionError, OSError, ValueError) as exc:
        return (
            f"realtime priority {priority} refused ({exc}): the 65090 stream runs in the ordinary scheduler; "
            "give tlog CAP_SYS_NICE or an RLIMIT_RTPRIO of at least it (systemd: LimitRTPRIO=), "
            "or set [isobus] realtime_priority = 0"
        )
    return ""


# the hitch command's guard -------------------------------------------------

IDLE, ENGAGED, HANDED_BACK, NOT_OFFERED = "idle", "engaged", "handed_back", "not_offered"


class HitchGuard:
    """When tlog's hitch command stream may run, on times (ns) of one clock; no I/O.

    Engaged by tlog's first command once the tractor offers the command;
    handed back (with the reason) by the operator (65093's exit code or limit
    status), a NACK, the tractor's status going silent for ``status_timeout_ns``,
    or tlog's own commands stopping for ``timeout_ns``."""

    def __init__(self, timeout_ns: int = 200_000_000, status_timeout_ns: int = 300_000_000) -> None:
        self.timeout_ns = timeout_ns
        self.status_timeout_ns = status_timeout_ns
        self.state = IDLE
        self.offered: bool | None = None  #: 65033's answer (None: not yet)
        self.last_cmd_ns: int | None = None
        self.last_status_ns: int | None = None
        self.reason = ""
        self.handbacks = 0
        self.engaged_ns = 0
        #: a status with all clear seen since engaging: until then an old exit code may be the last stream's
        self.acked = False
        #: how long after the stream's first frame the tractor may go on showing the status it showed before
        #: (its status every 100 ms, the first after it took the command clear); then the stream hands back
        self.ack_timeout_ns = 150_000_000
        self.first_sent_ns: int | None = None  #: this engagement's first 65090 frame
        #: (exit code, limit status) of the last 65093, and as it was when tlog engaged (None: none seen)
        self.last_seen: tuple[float, float] | None = None
        self.seen_at_engage: tuple[float, float] | None = None

    def facilities(self, supported: bool) -> None:
        self.offered = supported
        if not supported:
            self.state = NOT_OFFERED

    def command(self, now_ns: int) -> bool:
        """tlog's command at ``now_ns``: True when the stream carries it."""
        self.last_cmd_ns = now_ns
        if self.state == IDLE and self.offered:
            self.state, self.engaged_ns, self.acked = ENGAGED, now_ns, False
            self.first_sent_ns, self.seen_at_engage = None, self.last_seen
            if self.last_status_ns is None:
                self.last_status_ns = now_ns  # a tractor that never sends its status times out too
        return self.state == ENGAGED

    def status(self, now_ns: int, exit_code: float, limit: float) -> str | None:
        """65093 at ``now_ns``; the reason to hand back, if it is one."""
        self.last_status_ns = now_ns
        seen = (exit_code, limit)
        self.last_seen = seen
        if self.state != ENGAGED:
            return None
        clear = limit != LIMIT_OPERATOR and exit_code in (EXIT_ALL_CLEAR, 63)
        if not self.acked:
            self.acked = clear
            if clear:
                return None
            # before the tractor's first all-clear, a status it showed before engaging may be the last stream's
            # (an old exit code), but the operator appearing in it since is news: handed back at once. With no
            # status seen before engaging, the first one after stands for it.
            if self.seen_at_engage is None:
                self.seen_at_engage = seen
            elif _operator(seen) and not _operator(self.seen_at_engage):
                return self._refused(exit_code, limit)
            return self._ack_due(now_ns, exit_code)
        return self._refused(exit_code, limit)

    def _ack_due(self, now_ns: int, exit_code: float) -> str | None:
        """The hand-back when the tractor has not shown all clear ``ack_timeout_ns`` after the first frame."""
        since = self.first_sent_ns if self.first_sent_ns is not None else self.engaged_ns
        if self.acked or now_ns - since < self.ack_timeout_ns:
            return None
        return self._back(f"the tractor did not take the command (65093 exit/reason code {int(exit_code)})")

    def sent(self, now_ns: int) -> None:
        """A 65090 frame went out at ``now_ns``."""
        if self.state == ENGAGED and self.first_sent_ns is None:
            self.first_sent_ns = now_ns

    def _refused(self, exit_code: float, limit: float) -> str | None:
        if limit == LIMIT_OPERATOR:
            return self._back("operator override (65093 limit status: operator limited)")
        if exit_code == EXIT_OPERATOR_OVERRIDE:
            return self._back("operator override (65093 exit/reason code 3)")
        if exit_code == exit_code and exit_code not in (EXIT_ALL_CLEAR, 63):
            return self._back(f"the tractor stopped accepting the command (65093 exit/reason code {int(exit_code)})")
        return None

    def nack(self) -> str | None:
        return self._back("the tractor refused 65090 (NACK)") if self.state == ENGAGED else None

    def tick(self, now_ns: int) -> str | None:
        """The reason to hand back now, if one: a command or status timeout."""
        if self.state != ENGAGED:
            return None
        if self.last_cmd_ns is not None and now_ns - self.last_cmd_ns > self.timeout_ns:
            return self._back(f"no command from tlog's controller for {self.timeout_ns / 1e6:.0f} ms")
        if self.last_status_ns is not None and now_ns - self.last_status_ns > self.status_timeout_ns:
            return self._back(f"no hitch status (65093) for {self.status_timeout_ns / 1e6:.0f} ms")
        if not self.acked and self.last_seen is not None:
            return self._ack_due(now_ns, self.last_seen[0])
        return None

    def handback(self, why: str) -> str | None:
        return self._back(why) if self.state == ENGAGED else None

    def release(self) -> None:
        """tlog lets go (the implement lifted at the headland): the stream stops, no hand-back."""
        if self.state == ENGAGED:
            self.state = IDLE

    def _back(self, why: str) -> str:
        self.state, self.reason = HANDED_BACK, why
        self.handbacks += 1
        return why

    def enable(self) -> bool:
        """The operator re-enables after a hand-back: engaged again at tlog's next command."""
        if self.state == HANDED_BACK:
            self.state = IDLE
            return True
        return False


# the node on the bus -------------------------------------------------------


def _facility_supported(data: bytes) -> bool:
    """65033 byte 4 bit 8: rear hitch position command supported."""
    return len(data) >= 4 and bool(data[3] & 0x80)


class HitchCommander:
    """tlog's control function on the implement bus: address claim, 65033,
    the 65090 stream and its guard. ``pct_for_alpha`` maps tlog's target
    lower-link angle (deg) to the tractor's hitch position (%) (the inverse of
    the profile's fitted position-to-alpha map); ``alpha_for_volts`` tlog's
    valve voltage to the angle (the valve's lowering calibration), so that the
    valve side's ``apply`` is this node's too. ``on_event(kind, text)``:
    ``engaged``, ``handed_back``, ``not_offered``, ``claim_lost``."""

    def __init__(
        self,
        bus: can.BusABC,
        pct_for_alpha: Callable[[float], float],
        alpha_for_volts: Callable[[float], float] | None = None,
        name: Name | None = None,
        preferred_address: int = 0x80,
        tractor_address: int = TRACTOR_ECU,
        period_ms: float = 100.0,
        timeout_ms: float = 200.0,
        status_timeout_ms: float = 300.0,
        on_event: Callable[[str, str], None] | None = None,
        clock: Callable[[], int] | None = None,
        realtime_priority: int = 0,
    ) -> None:
        """``clock``: the time (ns) the stream's period and the guard's timeouts are
        counted in (the simulated tractor's own time; default the monotonic clock).
        ``realtime_priority``: the 65090 thread's SCHED_FIFO priority (1-99; 0: the
        ordinary scheduler); refused (no privilege), it says so with a
        ``realtime_refused`` event and streams on in the ordinary scheduler."""
        self.bus = bus
        self.realtime_priority = realtime_priority
        #: the 65090 thread's scheduling as it runs: "SCHED_FIFO N", "ordinary" or the refusal
        self.scheduling = "ordinary"
        self._clock = clock
        self.pct_for_alpha = pct_for_alpha
        self.alpha_for_volts = alpha_for_volts or (lambda v: v)
        self.claim = AddressClaim(name or Name(), preferred_address)
        self.tractor = tractor_address
        self.period_ns = int(period_ms * 1e6)
        self.guard = HitchGuard(int(timeout_ms * 1e6), int(status_timeout_ms * 1e6))
        self.guard.ack_timeout_ns = int(1.5 * period_ms * 1e6)  # the tractor's next status, and half a period
        self.on_event = on_event
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._wake = threading.Event()  #: an engagement: the stream sends its first frame now, not at its next slot
        self._target_raw = 0xFF
        self._announced = False
        self.sent = 0  #: 65090 frames sent
        self.sent_ns: list[int] = []  #: their send times (monotonic ns), kept when ``keep_times``
        self.keep_times = False
        self.bad_frames = 0  #: frames of the groups it reads that were too short: counted, dropped
        self.events: list[tuple[str, str]] = []
        self._threads = [
            threading.Thread(target=self._receive, name="tlog-isobus-rx", daemon=True),
            threading.Thread(target=self._stream, name="tlog-isobus-65090", daemon=True),
        ]

    # -- start-up ------------------------------------------------------------

    def start(self, facilities_timeout_s: float = 2.0) -> bool:
        """Claim an address and read 65033; True when the tractor offers the hitch command."""
        self._threads[0].start()
        self._send(self.claim.start(time.monotonic()))
        deadline = time.monotonic() + facilities_timeout_s + CLAIM_WAIT_S
        while not self.claim.ready(time.monotonic()):
            if self.claim.cannot_claim or time.monotonic() > deadline:
                self._event("claim_lost", "no address on the implement bus: the hitch stays on the voltage valve")
                return False
            time.sleep(0.01)
        sa = self.claim.address
        # a working set of one: itself, its own master
        self._send([(make_id(7, PGN_WORKING_SET_MASTER, sa, GLOBAL), bytes([1, *([0xFF] * 7)]))])
        asked = 0.0
        while self.guard.offered is None and time.monotonic() < deadline:
            if time.monotonic() - asked > 0.5:
                req = PGN_FACILITIES.to_bytes(3, "little")
                self._send([(make_id(6, PGN_REQUEST, self.claim.address, self.tractor), req)])
                asked = time.monotonic()
            time.sleep(0.01)
        if not self.guard.offered:
            if self.guard.offered is None:
                self.guard.facilities(False)
            self._event("not_offered", "the tractor does not offer the rear hitch position command (65033): "
                        "the hitch stays on the voltage valve")  # fmt: skip
            return False
        self._threads[1].start()
        return True

    # -- the valve side's interface -----------------------------------------

    def _now(self) -> int:
        return self._clock() if self._clock is not None else time.monotonic_ns()

    def apply(self, volts: float, active: bool, t_ns: int = 0) -> None:
        """tlog's command (a valve voltage, as the valve takes it)."""
        now = self._now()
        with self._lock:
            announce = False
            if not active or volts != volts:
                self._target_raw = 0xFF
                self.guard.release()
            else:
                pct = self.pct_for_alpha(self.alpha_for_volts(volts))
                self._target_raw = min(max(round(pct / 0.4), 0), 250)
                was = self.guard.state
                self.guard.command(now)
                # said once, and again after a hand-back (not at every pass's start)
                announce = was != ENGAGED and self.guard.state == ENGAGED and not self._announced
                self._announced = self._announced or announce
                if was != ENGAGED and self.guard.state == ENGAGED:
                    self._wake.set()
        if announce:
            self._event("engaged", "tlog commands the tractor's rear hitch (65090)")

    def command_pct(self, pct: float) -> None:
        """A hitch position (%) directly (tests, the calibration drive)."""
        now = self._now()
        with self._lock:
            self._target_raw = min(max(round(pct / 0.4), 0), 250)
            was = self.guard.state
            self.guard.command(now)
            if was != ENGAGED and self.guard.state == ENGAGED:
                self._wake.set()

    def handback(self) -> None:
        with self._lock:
            why = self.guard.handback("the valve side handed back")
        if why:
            self._event("handed_back", why)

    def enable(self) -> bool:
        with self._lock:
            ok = self.guard.enable()
            if ok:
                self._announced = False
            return ok

    @property
    def state(self) -> str:
        return self.guard.state

    # -- threads -------------------------------------------------------------

    def _send(self, frames: list[tuple[int, bytes]]) -> None:
        for cid, data in frames:
            try:
                self.bus.send(can.Message(arbitration_id=cid, data=data, is_extended_id=True))
            except can.CanError as exc:
                log.warning("isobus: send failed: %s", exc)

    def _receive(self) -> None:
        while not self._stop.is_set():
            try:
                msg = self.bus.recv(0.05)
            except (can.CanError, OSError, ValueError):
                return
            if msg is None or not msg.is_extended_id or msg.is_error_frame:
                continue
            self._frame(msg.arbitration_id, bytes(msg.data))

    def _frame(self, can_id: int, data: bytes) -> None:
        pgn, sa, da = parse_id(can_id)
        now_s = time.monotonic()
        out: list[tuple[int, bytes]] = []
        why = None
        with self._lock:
            if pgn == PGN_ADDRESS_CLAIMED:
                if len(data) < 8:
                    self.bad_frames += 1
                    return
                had = self.claim.address
                out = self.claim.on_claim(now_s, sa, int.from_bytes(data[:8], "little"))
                if had != self.claim.address:
                    why = self.guard.handback(f"address {had} lost to a higher-priority NAME")
            elif pgn == PGN_REQUEST and len(data) >= 3:
                if int.from_bytes(data[:3], "little") == PGN_ADDRESS_CLAIMED:
                    out = self.claim.on_request(da)
            elif sa == self.tractor and pgn == PGN_FACILITIES:
                if len(data) < 8:
                    self.bad_frames += 1
                    return
                self.guard.facilities(_facility_supported(data))
            elif sa == self.tractor and pgn == PGN_HITCH_STATUS:
                if len(data) < 8:
                    self.bad_frames += 1
                    return
                limit = (data[1] >> 3) & 0x7
                code = data[5] & 0x3F
                why = self.guard.status(self._now(), code, limit)
                if why:
                    self._target_raw = 0xFF
            elif (
                pgn == PGN_ACK
                and len(data) >= 8
                # to tlog's address, or (J1939-21) to the global address naming tlog's in byte 5
                and (da == self.claim.address or (da == GLOBAL and data[4] == self.claim.address))
                and data[0] in (1, 2, 3)
                and int.from_bytes(data[5:8], "little") == PGN_HITCH_COMMAND
            ):
                why = self.guard.nack()
        if out:
            self._send(out)
        if why:
            self._event("handed_back", why)

    def _realtime(self) -> None:
        """This thread under SCHED_FIFO at ``realtime_priority``, where the system allows it."""
        if self.realtime_priority <= 0:
            return
        why = set_realtime(self.realtime_priority)
        if why:
            self.scheduling = why
            self._event("realtime_refused", why)
        else:
            self.scheduling = f"SCHED_FIFO {self.realtime_priority}"

    def _stream(self) -> None:
        """65090 every ``period_ns`` on an absolute schedule while engaged."""
        self._realtime()
        nxt = self._now()
        while not self._stop.is_set():
            nxt += self.period_ns
            now = self._now()
            if nxt < now:  # fell behind (a paused process): start the schedule again, no burst
                nxt = now + self.period_ns
            if self._clock is None:
                self._wake.wait((nxt - now) / 1e9)
            else:  # another clock: look at it every millisecond
                while self._now() < nxt and not self._wake.wait(0.001):
                    pass
            if self._stop.is_set():
                return
            if self._wake.is_set():  # engaged: the first frame now, the schedule from it
                self._wake.clear()
                nxt = self._now()
            with self._lock:
                now = self._now()
                why = self.guard.tick(now)
                go = self.guard.state == ENGAGED and self._target_raw != 0xFF and self.claim.address != NULL_ADDRESS
                raw, sa = self._target_raw, self.claim.address
                if go:
                    self.guard.sent(now)
            if why:
                self._event("handed_back", why)
            if not go:
                continue
            data = bytes([0xFF, raw, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF])
            self._send([(make_id(3, PGN_HITCH_COMMAND, sa, self.tractor), data)])
            self.sent += 1
            if self.keep_times:
                self.sent_ns.append(time.monotonic_ns())

    def _event(self, kind: str, text: str) -> None:
        self.events.append((kind, text))
        log.warning("isobus: %s", text)
        if self.on_event is not None:
            try:
                self.on_event(kind, text)
            except Exception:
                log.exception("isobus: event callback failed")

    def close(self) -> None:
        self._stop.set()
        self._wake.set()
        for t in self._threads:
            if t.is_alive() and t is not threading.current_thread():
                t.join(1.0)


# the valve side's node on the hitch command -------------------------------


def alpha_for_volts_of(lower_v: tuple[float, ...], alpha_min: float, alpha_max: float) -> Callable[[float], float]:
    """tlog's valve voltage back to its target angle (deg): the lowering
    calibration inverted on a 0.01 deg grid (the angle the simulated valve holds too)."""
    import numpy as np

    grid = np.linspace(alpha_min, alpha_max, round((alpha_max - alpha_min) / 0.01) + 1)
    volts = np.polynomial.polynomial.polyval(grid, np.asarray(lower_v))
    order = np.argsort(volts)
    vs, gs = volts[order], grid[order]

    def f(v: float) -> float:
        return float(np.interp(v, vs, gs))

    return f


def on_valve(
    cmd: HitchCommander, valve: Callable[[], Any]
) -> tuple[Callable[[float, bool, int], None], Callable[[], None]]:
    """Bind the commander to a valve node (``valve()`` returns it once made):
    the node's ``apply`` and ``handback`` for it, and the commander's events
    as the valve's. A hand-back moves the valve's guard to fallback, so the
    operator's re-enable (the node's) is what lets the commander engage again."""
    from schemas import pb

    # the commander's hand-backs the valve's guard has taken into fallback: a hand-back is undone only by
    # the operator's re-enable after it reached the guard (a valve command racing the hand-back's event,
    # let through while the guard was still engaged, must not re-engage the stream)
    carried = [cmd.guard.handbacks]

    def event(kind: str, text: str) -> None:
        v = valve()
        if v is None:
            return
        if kind == "handed_back":
            n = cmd.guard.handbacks
            v.fallback(f"hitch command (65090): {text}; the tractor's own hitch control has it")
            carried[0] = n  # after the guard is in fallback: commands let through from here come after it
        elif kind == "engaged":
            v.report(pb.VALVE_ENGAGED, f"hitch command (65090): {text}")
        else:
            v.report(pb.REJECTED_INPUT, f"hitch command (65090): {text}")

    cmd.on_event = event

    def apply(volts: float, active: bool, t_ns: int) -> None:
        if cmd.state == HANDED_BACK:
            v = valve()
            if v is None or carried[0] != cmd.guard.handbacks:
                return  # the hand-back has not reached the valve's guard yet: nothing to re-enable
            cmd.enable()  # the valve node applies again only once the operator re-enabled
        cmd.apply(volts, active, t_ns)

    return apply, cmd.handback


def open_hitch_node(
    session: Any,
    config: Any,
    tractor: str,
    bus: can.BusABC,
    pct_for_alpha: Callable[[float], float],
    name: Name | None = None,
    preferred_address: int = 0x80,
    facilities_timeout_s: float = 2.0,
    engaged: bool = True,
) -> tuple[HitchCommander, Any]:
    """The valve side on a real tractor's implement bus: the commander
    started (address claimed, 65033 read) and a valve node on tlog's valve
    commands driving it, the commander's events the node's (``REJECTED_INPUT``
    for a refusal, ``VALVE_FALLBACK`` for a hand-back). Raises RuntimeError, with the reason, when the
    tractor does not offer the command (the hitch stays on the voltage valve)
    or no address could be claimed; the commander is closed then. ``engaged=False``:
    the valve node starts handed back (a restart mid-session waits for the operator)."""
    from logger.runtime.valve import ValveNode

    lk = config.linkage
    cmd = HitchCommander(
        bus,
        pct_for_alpha=pct_for_alpha,
        alpha_for_volts=alpha_for_volts_of(config.valve.lower_v, lk.alpha_min_deg, lk.alpha_max_deg),
        name=name,
        preferred_address=preferred_address,
        timeout_ms=config.valve.watchdog_ms,
        realtime_priority=config.isobus.realtime_priority,
    )
    # the valve node first: what the commander says while it starts (no address, not offered, a refused
    # real-time priority) is the valve side's event, in the recording
    holder: list[Any] = []
    apply, handback = on_valve(cmd, lambda: holder[0] if holder else None)
    node = ValveNode(session, tractor, apply, handback, config.valve.watchdog_ms, engaged=engaged)
    holder.append(node)
    if not cmd.start(facilities_timeout_s):
        cmd.close()
        node.close()
        raise RuntimeError(cmd.events[-1][1] if cmd.events else "the hitch command could not start")
    return cmd, node
