"""The live loop over real Zenoh sessions on loopback (scouting off, a port per test)."""

from __future__ import annotations

import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import zenoh

import schemas
from fieldsim import FieldSpec, HitchSpec, SimSpec
from logger.runtime import bus
from logger.runtime.nodes import ControllerNode, put_request
from logger.runtime.session import LiveSim
from processing.kinematics import alpha_for_depth_deg
from schemas import pb
from trials.closedloop import run
from trials.compare import RunStats

#: a long file: the test command starts it first (tests/conftest.py)
pytestmark = pytest.mark.slow


def _spec(preset, **kw):  # type: ignore[no-untyped-def]
    return SimSpec(
        seed=7, field=FieldSpec(passes=1, length_m=60), hitch=HitchSpec("tlog", alpha_for_depth_deg(400.0)), **kw
    )


@pytest.fixture()
def controller_process(endpoint: str, tmp_path):  # type: ignore[no-untyped-def]
    """`tlog node controller` in a process of its own, listening on this test's endpoint."""
    ready = tmp_path / "ready"
    exe = Path(sys.prefix) / "bin" / "tlog"
    p = subprocess.Popen(
        [str(exe), "node", "controller", "--listen", endpoint, "--tractor", "mf8480", "--ready-file", str(ready)],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    deadline = time.monotonic() + 30
    while not ready.exists() and time.monotonic() < deadline and p.poll() is None:
        time.sleep(0.05)
    assert ready.exists(), p.stdout.read() if p.stdout else ""
    yield p
    p.send_signal(signal.SIGTERM)
    out, _ = p.communicate(timeout=20)
    assert p.returncode == 0, out
    assert "commands" in out


def test_closed_loop_across_processes(preset, endpoint: str, controller_process) -> None:  # type: ignore[no-untyped-def]
    import dataclasses

    # the valve's watchdog (200 ms by default, on this process's simulated time) given 2 s: a CPU-starved
    # controller process on a shared machine is not what this test is about (tests/logger/runtime/test_valve.py is)
    cfg = dataclasses.replace(preset, valve=dataclasses.replace(preset.valve, watchdog_ms=2000.0))
    with LiveSim(
        cfg,
        _spec(preset),
        speed=1.0,
        bus_config=bus.BusConfig(connect=(endpoint,)),
        tractor="mf8480",
        controller=False,
    ) as live:
        time.sleep(0.5)  # the sessions find each other
        s = live.run(duration_s=26.0)
    assert not s.error
    assert set(s.published) == {"pins", "links", "pots", "encoders", "fuel", "gnss"}
    assert s.samples["pots"] >= 25_000 and s.published["gnss"] >= 250
    assert live.valve is not None and live.valve.last is not None and live.valve.last.active
    # about one command per 10 ms of the run reached the valve from the other process
    assert s.valve_received >= 2400
    # and the loop it closed is the loop the controller closes in-process over the same simulated time:
    # the true depth's figures agree (the simulated field is rough, so they are compared, not bounded)
    ref = _offline_figures(preset, _spec(preset), s.figures["sim_s"])
    assert abs(s.figures["depth_mean_mm"] - ref["depth_mean_mm"]) < 3.0, (s.figures, ref)
    assert abs(s.figures["depth_std_mm"] - ref["depth_std_mm"]) < 3.0, (s.figures, ref)
    assert abs(s.figures["in_band_share"] - ref["in_band_share"]) < 0.05, (s.figures, ref)
    assert abs(s.figures["depth_mean_mm"] - 400.0) < 20.0


def _offline_figures(preset, spec, sim_s: float) -> dict:  # type: ignore[no-untyped-def]
    """The same field closed in-process through the controller core for ``sim_s`` (the reference)."""
    st = RunStats("sim", preset.control.set_depth_mm, width_m=preset.implement.width_m)
    for step in run(preset, spec, True, until=lambda tr: tr.t_ns[-1] >= sim_s * 1e9, derived=False):
        st.add(step.truth)
    return st.as_dict()


def test_malformed_payload_is_counted_reported_and_changes_nothing(preset, endpoint: str) -> None:  # type: ignore[no-untyped-def]
    a = bus.open_session(bus.BusConfig(listen=(endpoint,)))
    b = bus.open_session(bus.BusConfig(connect=(endpoint,)))
    try:
        node = ControllerNode(b, preset, "t1")
        events: list[pb.Event] = []
        got = threading.Event()

        def on_event(sample: zenoh.Sample) -> None:
            events.append(schemas.decode(pb.Event, sample.payload.to_bytes()))
            got.set()

        sub = a.declare_subscriber(bus.event_key("t1", "controller"), on_event)
        time.sleep(0.3)
        before = dict(node.core.counts)
        a.put(bus.chain_key("t1", "pins"), b"\xff\x00 not protobuf")
        assert got.wait(5)
        assert node.rejected[bus.chain_key("t1", "pins")] == 1
        ev = events[0]
        assert ev.kind == pb.REJECTED_INPUT and ev.channel == bus.chain_key("t1", "pins") and ev.text
        assert node.core.counts == before and "pins" not in node.core.latest
        # a message of the wrong shape (values without matching samples) is refused too
        m = pb.DraughtPins()
        m.header.n_samples = 5
        schemas.fill_channel(m.left, "LLP", "kN", "V", 1.0, 0.0, [1, 2], [1.0, 2.0])
        out = node.handle("pins", schemas.encode(m))
        assert out.events[0].kind == "rejected_input" and not out.commands
        assert node.rejected[bus.chain_key("t1", "pins")] == 2
        sub.undeclare()
        node.close()
    finally:
        b.close()
        a.close()


def test_mode_change_over_zenoh_is_an_event(preset, endpoint: str) -> None:  # type: ignore[no-untyped-def]
    a = bus.open_session(bus.BusConfig(listen=(endpoint,)))
    b = bus.open_session(bus.BusConfig(connect=(endpoint,)))
    try:
        node = ControllerNode(b, preset, "t2")
        time.sleep(0.3)
        put_request(a, "t2", work_mode="fuel", set_depth_mm=350.0, origin="test")
        deadline = time.monotonic() + 5
        while time.monotonic() < deadline and node.core.work_mode != "fuel":
            time.sleep(0.02)
        assert node.core.work_mode == "fuel" and node.core.set_depth_mm == pytest.approx(350.0)
        assert [e.kind for e in node.events] == ["mode_changed", "settings_changed"]
        put_request(a, "t2", work_mode="nonsense")
        time.sleep(0.3)
        assert node.events[-1].kind == "rejected_input" and node.core.work_mode == "fuel"
        node.close()
    finally:
        b.close()
        a.close()


def test_control_requests_go_reliable_blocking_at_interactive_high_priority() -> None:
    import zenoh

    from logger.runtime.nodes import ControlRequests

    s = bus.open_session(bus.BusConfig())
    try:
        req = ControlRequests(s, "qos")
        p = req.pub
        assert p.reliability == zenoh.Reliability.RELIABLE
        assert p.congestion_control == zenoh.CongestionControl.BLOCK
        assert p.priority == zenoh.Priority.INTERACTIVE_HIGH
        assert str(p.key_expr) == bus.request_key("qos")
        req.close()
    finally:
        s.close()

