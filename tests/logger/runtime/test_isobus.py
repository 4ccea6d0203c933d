"""tlog on the implement bus: its address claim against a second node on a
python-can bus (a contention it wins, one it loses), and the 65090 stream
against a tractor node: only where 65033 offers it, every field but the rear
hitch 0xFF, handed back on the operator's override, on a NACK and when tlog's
commands stop, within 200 ms; the tractor bus across processes."""

from __future__ import annotations

import subprocess
import sys
import threading
import time
import uuid

import can
import numpy as np
import pytest

from logger.runtime.isobus import (
    ENGAGED,
    HANDED_BACK,
    NOT_OFFERED,
    NULL_ADDRESS,
    PGN_ACK,
    PGN_ADDRESS_CLAIMED,
    PGN_FACILITIES,
    PGN_HITCH_COMMAND,
    PGN_HITCH_STATUS,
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


def _tractor(bus: can.BusABC, stop: threading.Event, offered: bool, state: dict, sa: int = 0xF0) -> None:
    """A tractor ECU node: claims 0xF0, answers 65033, sends 65093 every 100 ms
    (``state``: exit code, limit status), records the 65090 frames it gets."""
    bus.send(can.Message(arbitration_id=make_id(6, PGN_ADDRESS_CLAIMED, sa), data=Name(identity=1, device_class=1,
             function=0x82, self_configurable=False).data(), is_extended_id=True))  # fmt: skip
    nxt = time.monotonic()
    while not stop.is_set():
        m = bus.recv(0.005)
        if m is not None:
            pgn, src, dst = parse_id(m.arbitration_id)
            if pgn == PGN_REQUEST and int.from_bytes(m.data[:3], "little") == PGN_FACILITIES and dst in (sa, 255):
                d = bytearray(8)
                d[3] = 0x80 if offered else 0
                bus.send(can.Message(arbitration_id=make_id(6, PGN_FACILITIES, sa), data=bytes(d), is_extended_id=True))
            elif pgn == PGN_HITCH_COMMAND:
                state["commands"].append((time.monotonic_ns(), bytes(m.data), src))
                if state.get("nack"):
                    # byte 5 names the address acknowledged; sent to it, or to the global address (J1939-21)
                    d = bytes([1, 0xFF, 0xFF, 0xFF, src, *PGN_HITCH_COMMAND.to_bytes(3, "little")])
                    to = 255 if state["nack"] == "global" else src
                    bus.send(can.Message(arbitration_id=make_id(6, PGN_ACK, sa, to), data=d, is_extended_id=True))
        if time.monotonic() >= nxt:
            nxt += 0.1
            d = bytearray([0x7D, 0x40 | (state["limit"] << 3) | 0x07, 0x7D, 0x00, 0x7D, state["exit"], 0xFF, 0xFF])
            bus.send(can.Message(arbitration_id=make_id(3, PGN_HITCH_STATUS, sa), data=bytes(d), is_extended_id=True))
            if state.get("set_at") is not None and state.get("t_set") is None:
                state["exit"], state["limit"] = state["set_at"]
                state["t_set"] = time.monotonic_ns()


@pytest.fixture
def tractor():  # type: ignore[no-untyped-def]
    made = []

    def start(offered: bool = True):  # type: ignore[no-untyped-def]
        ch = f"isobus-{uuid.uuid4().hex}"
        tb, mine = _bus(ch), _bus(ch)
        stop = threading.Event()
        state: dict = {"exit": 0, "limit": 0, "commands": []}
        t = threading.Thread(target=_tractor, args=(tb, stop, offered, state), daemon=True)
        t.start()
        cmd = HitchCommander(mine, pct_for_alpha=lambda a: a, timeout_ms=200.0)
        made.append((stop, t, tb, mine, cmd))
        return cmd, state

    yield start
    for stop, t, tb, mine, cmd in made:
        cmd.close()
        stop.set()
        t.join(2)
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
    cmd, state = tractor(offered=False)
    assert cmd.start() is False
    assert cmd.state == NOT_OFFERED and cmd.events[-1][0] == "not_offered"
    cmd.command_pct(40.0)
    time.sleep(0.3)
    assert state["commands"] == [] and cmd.sent == 0


def test_the_stream_carries_the_rear_hitch_only_and_stops_on_the_operators_override(tractor) -> None:  # type: ignore[no-untyped-def]
    cmd, state = tractor()
    assert cmd.start() is True
    assert cmd.claim.address == 0x80
    feed = _Feed(cmd, 40.0)
    assert _wait(lambda: len(state["commands"]) >= 5)
    assert cmd.state == ENGAGED
    for _t, data, src in state["commands"]:
        assert data == bytes([0xFF, 100, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF]) and src == 0x80  # 40 % / 0.4
    # the operator moves the lever: the tractor's status says so, and the stream stops
    state["set_at"] = (3, 1)
    assert _wait(lambda: cmd.state == HANDED_BACK)
    time.sleep(0.3)
    feed.end()
    t_set = state["t_set"]
    after = [t for t, _d, _s in state["commands"] if t > t_set]
    assert len(after) <= 2  # at most the frames already on their way
    assert all(t - t_set <= 200 * MS for t in after)
    assert "operator" in cmd.guard.reason and cmd.events[-1][0] == "handed_back"


def test_tlogs_commands_stopping_hand_back_within_200_ms(tractor) -> None:  # type: ignore[no-untyped-def]
    cmd, state = tractor()
    assert cmd.start()
    feed = _Feed(cmd, 30.0)
    assert _wait(lambda: len(state["commands"]) >= 3)
    last_cmd = feed.end()
    assert _wait(lambda: cmd.state == HANDED_BACK, 1.0)
    time.sleep(0.25)
    last_frame = max(t for t, _d, _s in state["commands"])
    # the controller's timeout is 200 ms, the stream's period 100 ms: the last frame goes out within 200 ms
    assert last_frame - last_cmd <= 200 * MS + 15 * MS
    assert "no command" in cmd.guard.reason
    # re-enabled, the next command engages again
    assert cmd.enable()
    cmd.apply(30.0, True)
    assert cmd.state == ENGAGED


@pytest.mark.parametrize("to", ["tlog", "global"])
def test_a_nack_hands_back(tractor, to: str) -> None:  # type: ignore[no-untyped-def]
    cmd, state = tractor()
    assert cmd.start()
    state["nack"] = to
    feed = _Feed(cmd, 20.0)
    assert _wait(lambda: cmd.state == HANDED_BACK)
    feed.end()
    assert "NACK" in cmd.guard.reason


def test_an_old_exit_code_from_the_last_stream_is_not_an_override() -> None:
    g = HitchGuard()
    g.facilities(True)
    g.command(0)
    assert g.status(50 * MS, 3, 0) is None  # the tractor has not seen the new stream yet
    assert g.status(150 * MS, 0, 0) is None and g.acked
    assert g.status(250 * MS, 5, 0) is not None and g.state == HANDED_BACK
    g2 = HitchGuard()
    g2.facilities(True)
    g2.command(0)
    assert g2.status(600 * MS, 3, 1) is not None  # never taken: handed back after the wait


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

    ch = f"node-{uuid.uuid4().hex}"
    tb, mine = _bus(ch), _bus(ch)
    stop = threading.Event()
    state: dict = {"exit": 0, "limit": 0, "commands": []}
    tt = threading.Thread(target=_tractor, args=(tb, stop, True, state), daemon=True)
    tt.start()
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
        assert _wait(lambda: len(state["commands"]) >= 3, 3.0)
        assert state["commands"][-1][1][1] == round(40.0 / 0.4)  # alpha 10 deg -> 40 % -> 100
        state["set_at"] = (3, 1)  # the operator's lever
        assert _wait(lambda: any(e.kind == pb.VALVE_FALLBACK for e in events), 2.0)
        assert "operator" in next(e.text for e in events if e.kind == pb.VALVE_FALLBACK)
        n = len(state["commands"])
        time.sleep(0.4)
        assert len(state["commands"]) <= n + 1  # the stream stopped
        state["exit"], state["limit"] = 0, 0  # the operator let go of the lever
        put_request(s, "ht", enabled=True, origin="operator")
        assert _wait(lambda: len(state["commands"]) > n + 2, 3.0)  # engaged again
        assert cmd.state == ENGAGED
    finally:
        go.set()
        feeder.join(2)
        node.close()
        cmd.close()
        sub.undeclare()
        s.close()
        stop.set()
        tt.join(2)
        tb.shutdown()
        mine.shutdown()
