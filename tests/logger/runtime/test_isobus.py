"""tlog on the implement bus: its address claim against a second node on a
python-can bus (a contention it wins, one it loses), and the 65090 stream
against the simulator's own tractor ECU (fieldsim.ecu, its frames packed from
the standard's field definitions, never tlog's) over a ``tlog_udp`` bus
(loopback multicast): only where 65033 offers it, every field but the rear
hitch 0xFF, handed back on the operator's override (at a pass's start too),
on a NACK and when tlog's commands stop, within 200 ms; the tractor bus
across processes."""

from __future__ import annotations

import subprocess
import sys
import threading
import time
import uuid

import can
import numpy as np
import pytest

from fieldsim.ecu import EcuSpec
from logger.runtime.ecunode import EcuNode
from logger.runtime.isobus import (
    ENGAGED,
    HANDED_BACK,
    NOT_OFFERED,
    NULL_ADDRESS,
    PGN_ACK,
    PGN_ADDRESS_CLAIMED,
    PGN_HITCH_COMMAND,
    PGN_REQUEST,
    AddressClaim,
    HitchCommander,
    HitchGuard,
    Name,
    make_id,
    parse_id,
)

MS = 1_000_000


def _bus(channel: str) -> can.BusABC:
    return can.Bus(interface="virtual", channel=channel, receive_own_messages=False)


def _claims(bus: can.BusABC, seconds: float) -> list[tuple[int, int]]:
    """(source, NAME) of every address claim seen for ``seconds``."""
    out = []
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        m = bus.recv(0.05)
        if m is not None and parse_id(m.arbitration_id)[0] == PGN_ADDRESS_CLAIMED:
            out.append((parse_id(m.arbitration_id)[1], int.from_bytes(m.data, "little")))
    return out


def test_the_name_packs_its_fields_where_iso_11783_5_has_them() -> None:
    n = Name(identity=0x1ABCDE, manufacturer=0x5A5, ecu_instance=5, function_instance=0x13, function=0x81,
             device_class=0x55, device_class_instance=0xA, industry_group=2, self_configurable=True)  # fmt: skip
    d = n.data()
    assert d[0] == 0xDE and d[1] == 0xBC and d[2] & 0x1F == 0x1A  # identity: 21 bits
    assert (d[2] >> 5) | (d[3] << 3) == 0x5A5  # manufacturer: 11 bits
    assert d[4] & 7 == 5 and d[4] >> 3 == 0x13
    assert d[5] == 0x81
    assert d[6] & 1 == 0 and d[6] >> 1 == 0x55  # reserved bit, then the device class
    assert d[7] & 0xF == 0xA and (d[7] >> 4) & 7 == 2 and d[7] >> 7 == 1


def test_a_contention_with_a_higher_name_is_defended_and_with_a_lower_one_lost() -> None:
    me = Name(identity=500)
    c = AddressClaim(me, 0x80)
    c.start(0.0)
    out = c.on_claim(0.1, 0x80, Name(identity=501).value)  # higher NAME: lower priority
    assert c.address == 0x80 and c.defended == 1 and parse_id(out[0][0])[1] == 0x80
    out = c.on_claim(0.2, 0x80, Name(identity=499).value)  # lower NAME wins
    assert c.lost == 1 and c.address == 0x81 and parse_id(out[0][0])[1] == 0x81
    assert not c.ready(0.3) and c.ready(0.46)  # 250 ms after the new claim
    fixed = AddressClaim(Name(identity=500, self_configurable=False), 0x80)
    fixed.start(0.0)
    out = fixed.on_claim(0.1, 0x80, Name(identity=3, self_configurable=False).value)
    assert fixed.address == NULL_ADDRESS and fixed.cannot_claim and parse_id(out[0][0])[1] == NULL_ADDRESS


def _loopback() -> str:
    """A ``tlog_udp`` channel of its own (group and port), so parallel tests never hear each other."""
    u = uuid.uuid4().int
    return f"239.74.{u % 256}.{1 + (u >> 8) % 254}:{45000 + (u >> 16) % 1000}"


def _nack(bus: can.BusABC, to: str, src: int, sa: int = 0xF0) -> None:
    """A NACK of 65090 (J1939-21 acknowledgement, control byte 1; byte 5 the address acknowledged), to
    ``src`` or to the global address. The simulated ECU never sends one: a second node on the bus does."""
    d = bytes([1, 0xFF, 0xFF, 0xFF, src, *PGN_HITCH_COMMAND.to_bytes(3, "little")])
    bus.send(can.Message(arbitration_id=make_id(6, PGN_ACK, sa, 255 if to == "global" else src), data=d,
                         is_extended_id=True))  # fmt: skip


def _status(data: bytes) -> tuple[int, int]:
    """(exit/reason code, limit status) of a 65093, by the standard's layout (byte 6 bits 6-1, byte 2 bits 6-4)."""
    return data[5] & 0x3F, (data[1] >> 3) & 0x7


@pytest.fixture
def tractor(preset):  # type: ignore[no-untyped-def]
    """The simulator's own tractor ECU (fieldsim.ecu) in the yard, on a ``tlog_udp`` bus
    (loopback multicast) with tlog's commander on a second bus of the same channel."""
    made = []

    def start(offered: bool = True):  # type: ignore[no-untyped-def]
        ch = _loopback()
        tb, mine = can.Bus(interface="tlog_udp", channel=ch), can.Bus(interface="tlog_udp", channel=ch)
        ecu = EcuNode(tb, preset, EcuSpec(hitch_command_supported=offered)).start()
        cmd = HitchCommander(mine, pct_for_alpha=lambda a: a, timeout_ms=200.0)
        made.append((ecu, tb, mine, cmd))
        return cmd, ecu

    yield start
    for ecu, tb, mine, cmd in made:
        cmd.close()
        ecu.close()
        tb.shutdown()
        mine.shutdown()


class _Feed:
    """tlog's controller: a valve command every 20 ms until stopped."""

    def __init__(self, cmd: HitchCommander, volts: float) -> None:
        self.stop = threading.Event()
        self.last_ns = 0
        self.t = threading.Thread(target=self._run, args=(cmd, volts), daemon=True)
        self.t.start()

    def _run(self, cmd: HitchCommander, volts: float) -> None:
        while not self.stop.is_set():
            cmd.apply(volts, True)
            self.last_ns = time.monotonic_ns()
            self.stop.wait(0.02)

    def end(self) -> int:
        self.stop.set()
        self.t.join(2)
        return self.last_ns


def _wait(pred, seconds: float = 2.0) -> bool:  # type: ignore[no-untyped-def]
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        if pred():
            return True
        time.sleep(0.005)
    return bool(pred())


def test_without_the_facility_no_65090_is_sent(tractor) -> None:  # type: ignore[no-untyped-def]
    cmd, ecu = tractor(offered=False)
    assert cmd.start() is False
    assert cmd.state == NOT_OFFERED and cmd.events[-1][0] == "not_offered"
    cmd.command_pct(40.0)
    time.sleep(0.3)
    assert ecu.commands == [] and cmd.sent == 0 and ecu.ecu.commands == 0


def _override_seen_ns(ecu: EcuNode, after_ns: int) -> int:
    """When the ECU first sent a 65093 naming the operator (limit status 1) after ``after_ns``."""
    return min(t for t, d in ecu.statuses if t > after_ns and _status(d)[1] == 1)


def test_the_stream_carries_the_rear_hitch_only_and_stops_on_the_operators_override(tractor) -> None:  # type: ignore[no-untyped-def]
    cmd, ecu = tractor()
    assert cmd.start() is True
    assert cmd.claim.address == 0x80
    feed = _Feed(cmd, 40.0)
    assert _wait(lambda: len(ecu.commands) >= 5)
    assert cmd.state == ENGAGED and ecu.ecu.obeying  # the simulated tractor obeys the stream
    for _t, data, src in ecu.commands:
        assert data == bytes([0xFF, 100, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF]) and src == 0x80  # 40 % / 0.4
    assert _wait(lambda: abs(ecu.ecu.hitch.alpha - ecu.ecu.hitch.config.linkage.alpha_max_deg) < 20, 3.0)
    # the operator moves the lever: the tractor's status says so, and the stream stops
    t_lever = time.monotonic_ns()
    ecu.lever()
    assert _wait(lambda: cmd.state == HANDED_BACK)
    time.sleep(0.3)
    feed.end()
    t_set = _override_seen_ns(ecu, t_lever)
    after = [t for t, _d, _s in ecu.commands if t > t_set]
    assert len(after) <= 2  # at most the frames already on their way
    assert all(t - t_set <= 200 * MS for t in after)
    assert "operator" in cmd.guard.reason and cmd.events[-1][0] == "handed_back"
    assert not ecu.ecu.obeying


def test_an_override_at_a_pass_start_hands_back_within_200_ms(tractor) -> None:  # type: ignore[no-untyped-def]
    """The headland: tlog lets go, the stream stops, the tractor times it out (exit code 5). At the next
    pass's start tlog engages again and the operator moves the lever before the tractor has shown the new
    stream all clear: the hand-back comes within 200 ms of the engagement, not after the ack window."""
    cmd, ecu = tractor()
    handed: list[int] = []
    cmd.on_event = lambda kind, _text: handed.append(time.monotonic_ns()) if kind == "handed_back" else None
    assert cmd.start() is True
    feed = _Feed(cmd, 40.0)
    assert _wait(lambda: ecu.ecu.obeying and cmd.guard.acked, 3.0)
    feed.end()
    cmd.apply(0.0, False)  # the headland: tlog lets go (no hand-back)
    assert _wait(lambda: _status(ecu.statuses[-1][1])[0] == 5, 2.0)  # the tractor timed the stream out
    assert cmd.state != HANDED_BACK and not handed
    # the pass starts just after a status, the lever 20 ms later: the tractor's next status names the operator
    ecu.status_sent.clear()
    assert ecu.status_sent.wait(1.0)
    t_engage = time.monotonic_ns()
    feed = _Feed(cmd, 5.0)  # the controller's commands again, every 20 ms
    ecu.lever(0.02)
    assert _wait(lambda: cmd.state == HANDED_BACK, 1.0)
    feed.end()
    assert handed and "operator" in cmd.guard.reason
    t_seen = _override_seen_ns(ecu, t_engage)
    assert not cmd.guard.acked  # the tractor never showed this stream all clear
    assert handed[0] - t_engage <= 200 * MS
    assert handed[0] - t_seen <= 50 * MS  # as soon as the status arrived


def test_tlogs_commands_stopping_hand_back_within_200_ms(tractor) -> None:  # type: ignore[no-untyped-def]
    cmd, ecu = tractor()
    assert cmd.start()
    feed = _Feed(cmd, 30.0)
    assert _wait(lambda: len(ecu.commands) >= 3)
    last_cmd = feed.end()
    assert _wait(lambda: cmd.state == HANDED_BACK, 1.0)
    time.sleep(0.25)
    last_frame = max(t for t, _d, _s in ecu.commands)
    # the controller's timeout is 200 ms, the stream's period 100 ms: the last frame goes out within 200 ms
    assert last_frame - last_cmd <= 200 * MS + 15 * MS
    assert "no command" in cmd.guard.reason
    # re-enabled, the next command engages again
    assert cmd.enable()
    cmd.apply(30.0, True)
    assert cmd.state == ENGAGED


@pytest.mark.parametrize("to", ["tlog", "global"])
def test_a_nack_hands_back(tractor, to: str) -> None:  # type: ignore[no-untyped-def]
    cmd, ecu = tractor()
    assert cmd.start()
    feed = _Feed(cmd, 20.0)
    assert _wait(lambda: len(ecu.commands) >= 2)
    other = can.Bus(interface="tlog_udp", channel=ecu.bus.channel_info.split()[-1])
    try:
        _nack(other, to, cmd.claim.address)
        assert _wait(lambda: cmd.state == HANDED_BACK)
    finally:
        other.shutdown()
    feed.end()
    assert "NACK" in cmd.guard.reason


def test_an_old_exit_code_from_the_last_stream_is_not_an_override() -> None:
    g = HitchGuard()
    g.facilities(True)
    g.command(0)
    g.sent(1 * MS)
    assert g.status(50 * MS, 3, 0) is None  # the tractor has not seen the new stream yet
    assert g.status(150 * MS, 0, 0) is None and g.acked
    assert g.status(250 * MS, 5, 0) is not None and g.state == HANDED_BACK
    g2 = HitchGuard()
    g2.facilities(True)
    g2.command(0)
    g2.sent(1 * MS)
    assert g2.status(100 * MS, 3, 1) is None  # the status as it was: it may be the last stream's
    assert g2.status(200 * MS, 3, 1) is not None  # never taken: handed back after the wait, 150 ms from the first frame


def test_the_operator_appearing_before_the_first_all_clear_hands_back_at_once() -> None:
    """At a pass's start the tractor still shows the last stream's timeout (exit code 5); the operator's
    lever (limit status 1) appearing before its first all-clear is news, not an old code."""
    g = HitchGuard()
    g.facilities(True)
    g.status(0, 5, 0)  # between passes: the tractor timed the last stream out
    g.command(10 * MS)
    g.sent(10 * MS)
    assert g.status(20 * MS, 5, 0) is None  # the old code: wait for the tractor's answer
    assert g.status(40 * MS, 5, 1) is not None and "operator" in g.reason  # at once, 30 ms after engaging
    # a tractor that goes on showing the same old code is given up on at the ack window, by the stream's tick
    g3 = HitchGuard()
    g3.facilities(True)
    g3.status(0, 5, 0)
    g3.command(10 * MS)
    g3.sent(10 * MS)
    assert g3.tick(100 * MS) is None
    assert g3.tick(160 * MS) is not None and "did not take" in g3.reason


def test_an_address_contention_on_the_bus_the_other_name_wins() -> None:
    ch = f"claim-{uuid.uuid4().hex}"
    other, mine, watch = _bus(ch), _bus(ch), _bus(ch)
    cmd = HitchCommander(mine, pct_for_alpha=lambda a: a, name=Name(identity=900))
    try:
        cmd._threads[0].start()
        cmd._send(cmd.claim.start(time.monotonic()))
        time.sleep(0.05)
        # the second node claims 0x80 with a lower NAME (higher priority)
        other.send(can.Message(arbitration_id=make_id(6, PGN_ADDRESS_CLAIMED, 0x80), data=Name(identity=10).data(),
                               is_extended_id=True))  # fmt: skip
        seen = _claims(watch, 0.4)
        assert (0x80, Name(identity=900).value) in seen
        assert (0x81, Name(identity=900).value) in seen  # tlog moved on
        assert cmd.claim.address == 0x81 and cmd.claim.lost == 1
        # and a claim of 0x81 by a higher NAME is defended
        other.send(can.Message(arbitration_id=make_id(6, PGN_ADDRESS_CLAIMED, 0x81), data=Name(identity=5000).data(),
                               is_extended_id=True))  # fmt: skip
        seen = _claims(watch, 0.3)
        assert seen.count((0x81, Name(identity=900).value)) >= 1 and cmd.claim.address == 0x81
        # a request for address claimed is answered
        other.send(can.Message(arbitration_id=make_id(6, PGN_REQUEST, 0xFE, 0xFF),
                               data=PGN_ADDRESS_CLAIMED.to_bytes(3, "little"), is_extended_id=True))  # fmt: skip
        assert (0x81, Name(identity=900).value) in _claims(watch, 0.3)
    finally:
        cmd.close()
        for b in (other, mine, watch):
            b.shutdown()


def test_the_loopback_bus_carries_frames_between_processes() -> None:
    ch = f"239.74.163.27:{43200 + uuid.uuid4().int % 500}"
    bus = can.Bus(interface="tlog_udp", channel=ch)
    try:
        code = (
            "import can\n"
            f"b = can.Bus(interface='tlog_udp', channel='{ch}')\n"
            "m = b.recv(10)\n"
            "b.send(can.Message(arbitration_id=m.arbitration_id + 1, data=bytes(reversed(m.data)),\n"
            "                   is_extended_id=True))\n"
            "b.shutdown()\n"
        )
        p = subprocess.Popen([sys.executable, "-c", code])
        got = None
        for _ in range(60):  # until the other process listens
            bus.send(can.Message(arbitration_id=0x0CFE45F0, data=b"\x01\x02\x03", is_extended_id=True))
            got = bus.recv(0.1)
            if got is not None:
                break
        p.wait(10)
        assert got is not None and got.arbitration_id == 0x0CFE45F1 and bytes(got.data) == b"\x03\x02\x01"
        assert got.is_extended_id
    finally:
        bus.shutdown()


def test_the_valve_node_drives_the_hitch_command_and_its_hand_back_waits_for_the_operator(preset) -> None:  # type: ignore[no-untyped-def]
    """The valve side on a real tractor's bus (``tlog node hitch``): tlog's valve
    commands on Zenoh become 65090's position through the hitch map; the
    operator's lever raises VALVE_FALLBACK; the re-enable brings the stream back."""
    import schemas
    from logger.runtime import bus as zbus
    from logger.runtime.isobus import open_hitch_node
    from logger.runtime.nodes import put_request
    from schemas import pb

    ch = _loopback()
    tb, mine = can.Bus(interface="tlog_udp", channel=ch), can.Bus(interface="tlog_udp", channel=ch)
    ecu = EcuNode(tb, preset).start()
    s = zbus.open_session(zbus.BusConfig())
    events: list[pb.Event] = []
    sub = s.declare_subscriber(zbus.event_key("ht", "valve"), lambda x: events.append(
        schemas.decode(pb.Event, x.payload.to_bytes())))  # fmt: skip
    cmd, node = open_hitch_node(s, preset, "ht", mine, pct_for_alpha=lambda a: 50.0 - a)
    pub = zbus.control_publisher(s, zbus.valve_key("ht"))
    volts = float(np.polynomial.polynomial.polyval(10.0, np.asarray(preset.valve.lower_v)))
    go = threading.Event()

    def controller() -> None:
        i = 0
        while not go.is_set():
            pub.put(schemas.encode(pb.ValveCommand(seq=i, t_ns=i * 10 * MS, command_v=volts, active=True)))
            i += 1
            go.wait(0.01)

    feeder = threading.Thread(target=controller, daemon=True)
    feeder.start()
    try:
        assert _wait(lambda: len(ecu.commands) >= 3, 3.0)
        assert ecu.commands[-1][1][1] == round(40.0 / 0.4)  # alpha 10 deg -> 40 % -> 100
        assert _wait(lambda: ecu.ecu.obeying, 2.0)
        ecu.lever()  # the operator's lever
        assert _wait(lambda: any(e.kind == pb.VALVE_FALLBACK for e in events), 2.0)
        assert "operator" in next(e.text for e in events if e.kind == pb.VALVE_FALLBACK)
        assert node.state == "fallback" and not ecu.ecu.obeying
        n = len(ecu.commands)
        time.sleep(0.5)
        assert len(ecu.commands) <= n + 1  # the stream stopped
        put_request(s, "ht", enabled=True, origin="operator")
        assert _wait(lambda: len(ecu.commands) > n + 2, 3.0)  # engaged again
        assert cmd.state == ENGAGED
        assert _wait(lambda: ecu.ecu.obeying, 2.0)  # a new stream: the tractor takes it again
    finally:
        go.set()
        feeder.join(2)
        node.close()
        cmd.close()
        sub.undeclare()
        s.close()
        ecu.close()
        tb.shutdown()
        mine.shutdown()


def test_the_valve_nodes_fallback_is_public_and_waits_for_the_operator(preset) -> None:  # type: ignore[no-untyped-def]
    """``ValveNode.fallback(reason)``: the guard in fallback with one VALVE_FALLBACK event naming the
    reason; commands are not applied until the operator re-enables (the path on_valve takes)."""
    import schemas
    from logger.runtime import bus as zbus
    from logger.runtime.nodes import put_request
    from logger.runtime.valve import ValveNode
    from schemas import pb

    s = zbus.open_session(zbus.BusConfig())
    applied: list[float] = []
    node = ValveNode(s, "vf", lambda v, a, t: applied.append(v), None, 200.0)
    pub = zbus.control_publisher(s, zbus.valve_key("vf"))
    try:
        for i in range(3):
            pub.put(schemas.encode(pb.ValveCommand(seq=i, t_ns=i * MS, command_v=1.0, active=True)))
        assert _wait(lambda: len(applied) == 3)
        assert node.fallback("the tractor took the hitch") is True
        assert node.fallback("again") is False  # already handed back: one fallback counted
        assert node.state == "fallback" and node.guard.fallbacks == 1
        assert next(e.text for e in node.events if e.kind == pb.VALVE_FALLBACK) == "the tractor took the hitch"
        stop = threading.Event()

        def feed() -> None:
            i = 3
            while not stop.is_set():
                pub.put(schemas.encode(pb.ValveCommand(seq=i, t_ns=i * MS, command_v=2.0, active=True)))
                i += 1
                stop.wait(0.01)

        th = threading.Thread(target=feed, daemon=True)
        th.start()
        time.sleep(0.1)
        assert len(applied) == 3  # not applied while handed back
        put_request(s, "vf", enabled=True, origin="operator")
        assert _wait(lambda: len(applied) > 3)
        stop.set()
        th.join(2)
        assert node.state == "engaged" and applied[-1] == 2.0
    finally:
        node.close()
        s.close()


def test_the_stream_thread_runs_under_sched_fifo_when_asked(tractor) -> None:  # type: ignore[no-untyped-def]
    """``[isobus] realtime_priority``: the 65090 thread alone under SCHED_FIFO (this container runs tests as
    root, where it is allowed); the rest of the process keeps the ordinary scheduler."""
    import os

    if os.geteuid() != 0:
        pytest.skip("SCHED_FIFO needs root or CAP_SYS_NICE; the refusal is tested below")
    cmd, ecu = tractor()
    cmd.realtime_priority = 10
    assert cmd.start()
    assert _wait(lambda: cmd.scheduling != "ordinary")
    tid = cmd._threads[1].native_id
    assert tid is not None
    assert cmd.scheduling == "SCHED_FIFO 10"
    assert os.sched_getscheduler(tid) == os.SCHED_FIFO and os.sched_getparam(tid).sched_priority == 10
    assert os.sched_getscheduler(0) == os.SCHED_OTHER  # this (the test's) thread is untouched
    feed = _Feed(cmd, 40.0)
    assert _wait(lambda: len(ecu.commands) >= 3)
    feed.end()


def test_a_refused_realtime_priority_says_why() -> None:
    """Without the privilege (a process that dropped root to nobody), the refusal names what to grant and the
    commander reports it as a ``realtime_refused`` event (its 65090 thread stays in the ordinary scheduler)."""
    import os

    if os.geteuid() != 0:
        pytest.skip("dropping to an unprivileged user needs root")
    code = (
        "import os, resource\n"
        "from logger.runtime.isobus import set_realtime\n"  # before: the interpreter's files may be root's only
        "resource.setrlimit(resource.RLIMIT_RTPRIO, (0, 0))\n"
        "os.setgid(65534); os.setuid(65534)\n"
        "print(set_realtime(50))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert "realtime priority 50 refused" in out.stdout and "CAP_SYS_NICE" in out.stdout
    assert "realtime_priority = 0" in out.stdout


def test_a_tractor_without_the_facility_is_the_valve_sides_event(preset) -> None:  # type: ignore[no-untyped-def]
    """What the commander says while it starts (here: 65033 without the facility) reaches the valve
    side's events (REJECTED_INPUT on tlog/<t>/event/valve, so the recording says why), and the node
    refuses to start."""
    import schemas
    from logger.runtime import bus as zbus
    from logger.runtime.isobus import open_hitch_node
    from schemas import pb

    ch = _loopback()
    tb, mine = can.Bus(interface="tlog_udp", channel=ch), can.Bus(interface="tlog_udp", channel=ch)
    ecu = EcuNode(tb, preset, EcuSpec(hitch_command_supported=False)).start()
    s = zbus.open_session(zbus.BusConfig())
    events: list[pb.Event] = []
    sub = s.declare_subscriber(zbus.event_key("nf", "valve"), lambda x: events.append(
        schemas.decode(pb.Event, x.payload.to_bytes())))  # fmt: skip
    try:
        with pytest.raises(RuntimeError, match="does not offer"):
            open_hitch_node(s, preset, "nf", mine, pct_for_alpha=lambda a: a)
        assert _wait(lambda: any(e.kind == pb.REJECTED_INPUT for e in events), 2.0)
        assert "does not offer the rear hitch position command" in events[-1].text
        assert ecu.commands == []
    finally:
        sub.undeclare()
        s.close()
        ecu.close()
        tb.shutdown()
        mine.shutdown()
