"""When a node dies: `tlog record --processes` on the simulated tractor,
real processes on real Zenoh (loopback), each node killed with SIGKILL
mid-pass, one at a time: the supervisor starts it again, no other node
stops, the recording shows the gap; and the valve's watchdog hands the
linkage back to the tractor when the controller dies, taking tlog's
commands again only once the controller is back and the operator re-enables."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import pytest

import schemas
from logger.runtime import bus
from logger.runtime.nodes import put_request
from schemas import pb
from storage.mcap_io import META_ACCOUNTING, read_metadata
from storage.mcap_scan import describe

TRACTOR = "mf8480"


class _Watcher:
    """The test's own view of the bus: every event, the newest derived state,
    the valve's drive (wall time, active) and message arrivals per key."""

    def __init__(self, endpoint: str) -> None:
        self.s = bus.open_session(bus.BusConfig(connect=(endpoint,), listen=("tcp/127.0.0.1:0",)))
        self.lock = threading.Lock()
        self.events: list[tuple[float, str, pb.Event]] = []
        self.derived: pb.DerivedState | None = None
        self.drive: list[tuple[float, bool]] = []
        self.seen: dict[str, list[float]] = {}
        self._subs = [
            self.s.declare_subscriber(bus.all_keys(TRACTOR), self._on),
            self.s.declare_subscriber(f"tlogsim/{TRACTOR}/drive", self._on_drive),
        ]

    def _on(self, sample: Any) -> None:
        key, now = str(sample.key_expr), time.monotonic()
        with self.lock:
            self.seen.setdefault(key.split("/", 2)[2], []).append(now)
            if "/event/" in key:
                self.events.append((now, key.rsplit("/", 1)[1], schemas.decode(pb.Event, sample.payload.to_bytes())))
            elif key.endswith("/derived/state"):
                self.derived = schemas.decode(pb.DerivedState, sample.payload.to_bytes())

    def _on_drive(self, sample: Any) -> None:
        cmd = schemas.decode(pb.ValveCommand, sample.payload.to_bytes())
        with self.lock:
            self.drive.append((time.monotonic(), cmd.active))

    def kinds(self, origin: str, since: float = 0.0) -> list[tuple[float, int, str]]:
        with self.lock:
            return [(t, e.kind, e.text) for t, o, e in self.events if o == origin and t >= since]

    def arrivals(self, key: str, t0: float, t1: float) -> int:
        with self.lock:
            return sum(t0 <= t <= t1 for t in self.seen.get(key, []))

    def close(self) -> None:
        self.s.close()


def _wait(cond: Callable[[], Any], timeout: float, what: str) -> Any:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        v = cond()
        if v:
            return v
        time.sleep(0.05)
    raise AssertionError(f"timed out waiting for {what}")


def _status(out: Path) -> dict[str, dict[str, Any]]:
    try:
        return {d["name"]: d for d in json.loads((out / "nodes" / "status.json").read_text())}
    except (OSError, ValueError):
        return {}


def _restarted(out: Path, name: str) -> dict[str, dict[str, Any]] | None:
    st = _status(out)
    return st if st.get(name, {}).get("restarts") == 1 and st[name]["alive"] else None


def _engaged(w: _Watcher) -> None:
    """Re-enable the valve if its watchdog handed back on its own (a node starved of the CPU on a shared
    machine for 200 ms is, to the watchdog, a dead controller: it does its job)."""
    with w.lock:
        states = [(t, e.kind) for t, o, e in w.events if o == "valve" and e.kind in (pb.VALVE_FALLBACK,
                                                                                      pb.VALVE_ENGAGED)]  # fmt: skip
    if states and states[-1][1] == pb.VALVE_FALLBACK:
        t = time.monotonic()
        put_request(w.s, TRACTOR, enabled=True, origin="test")
        _wait(lambda: [e for e in w.kinds("valve", t) if e[1] == pb.VALVE_ENGAGED], 20, "engaged again")


def _kill(name: str, w: _Watcher, out: Path) -> dict[str, Any]:
    """Kill one node mid-pass with SIGKILL and follow what happens until it is back (and re-enabled)."""
    _wait(lambda: w.derived is not None and w.derived.lowered, 60, f"in work before killing the {name}")
    if name == "controller":
        _engaged(w)
    before = {n: s["pid"] for n, s in _status(out).items()}
    t_kill = time.monotonic()
    os.kill(before[name], signal.SIGKILL)
    o: dict[str, Any] = {"before": before, "t_kill": t_kill}
    if name == "controller":
        # handed back within the watchdog's time (plus the wall clock's slack on a busy machine)
        o["fallback"] = _wait(
            lambda: [e for e in w.kinds("valve", t_kill) if e[1] == pb.VALVE_FALLBACK], 10, "the fallback"
        )
        put_request(w.s, TRACTOR, enabled=True, origin="test-too-early")  # the controller is not back yet
        o["refused"] = _wait(
            lambda: [e for e in w.kinds("valve", t_kill) if e[1] == pb.REJECTED_INPUT], 10, "the refusal"
        )
    st = _wait(lambda: _restarted(out, name), 60, f"the {name} restarted")
    o["after"] = {n: s["pid"] for n, s in st.items()}
    t_back = o["t_back"] = time.monotonic()
    if name in ("controller", "valve"):
        # commands come again, and are not taken before the operator's enable
        _wait(lambda: w.arrivals("control/valve", t_back, time.monotonic() + 1) > 20, 20, "commands")
        time.sleep(0.5)
        t_enable = o["t_enable"] = time.monotonic()
        put_request(w.s, TRACTOR, enabled=True, origin="operator")
        o["engaged"] = _wait(
            lambda: [e for e in w.kinds("valve", t_enable) if e[1] == pb.VALVE_ENGAGED], 10, "engaged"
        )
        _wait(lambda: any(a and t > t_enable for t, a in w.drive), 10, "tlog driving the valve again")
    return o


@pytest.fixture(scope="module")
def day(tmp_path_factory: pytest.TempPathFactory) -> SimpleNamespace:
    """The scenario, run once: (the outcome of each kill, the watcher, the files)."""
    import socket

    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        endpoint = f"tcp/127.0.0.1:{sock.getsockname()[1]}"
    out = tmp_path_factory.mktemp("kills")
    cmd = [sys.executable, "-P", "-m", "logger.cli", "record", "--processes", "--out", str(out), "--listen", endpoint,
           "--speed", "2", "--passes", "1", "--length", "300", "--no-display", "--log-every", "5", "--no-fsync",
           "--no-info", "--min-free", "0"]  # fmt: skip
    parent = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    w = None
    outcome: dict[str, Any] = {}
    failed: BaseException | None = None
    try:
        _wait(lambda: len(_status(out)) == 4 and all(s["alive"] for s in _status(out).values()), 90, "the nodes")
        w = _Watcher(endpoint)
        _wait(lambda: w.derived is not None and w.derived.lowered, 90, "the implement in work")
        for name in ("recorder", "controller", "valve", "sensors"):
            outcome[name] = _kill(name, w, out)
        time.sleep(1.0)
    except BaseException as exc:  # said below with what the nodes said
        failed = exc
    finally:
        parent.send_signal(signal.SIGTERM)
        try:
            text, _ = parent.communicate(timeout=60)
        except subprocess.TimeoutExpired:
            parent.kill()
            text, _ = parent.communicate()
        if w is not None:
            w.close()
    if failed is not None or parent.returncode != 0:
        logs = "".join(f"--- {p.name}\n{p.read_text()[-3000:]}" for p in sorted((out / "nodes").glob("*.log")))
        raise AssertionError(f"{failed!r}; tlog record exit {parent.returncode}:\n{text}\n{logs}")
    return SimpleNamespace(outcome=outcome, w=w, out=out, text=text, files=sorted(out.glob("*.mcap")))


@pytest.mark.parametrize("name", ["recorder", "controller", "valve", "sensors"])
def test_a_killed_node_is_restarted_and_no_other_node_stops(day: SimpleNamespace, name: str) -> None:
    o = day.outcome[name]
    assert o["after"][name] != o["before"][name]
    others = {n for n in o["before"] if n != name}
    assert {n: o["after"][n] for n in others} == {n: o["before"][n] for n in others}
    assert "Traceback" not in (day.out / "nodes" / f"{name}.log").read_text()
    # the others kept at it while it was down
    w, t0, t1 = day.w, o["t_kill"] + 0.3, o["t_back"] - 0.3
    if t1 > t0 and name != "sensors":
        assert w.arrivals("pots/data", t0, t1) > 10 * (t1 - t0)  # the sensors went on (100 blocks/s, x2)
    if t1 > t0 and name == "sensors":
        assert w.arrivals("pots/data", t0 + 0.5, t1) == 0  # nobody else publishes its chains


def test_the_supervisor_tells_the_recording_of_each_death_and_restart(day: SimpleNamespace) -> None:
    sup = [(k, txt) for _t, k, txt in day.w.kinds("supervisor")]
    for name in ("controller", "valve", "sensors"):
        assert any(k == pb.NODE_EXITED and f"node {name} " in t and "SIGKILL" in t for k, t in sup), sup
        assert any(k == pb.NODE_RESTARTED and f"node {name} restarted" in t for k, t in sup), sup
    # in the files too (the recorder's own death it cannot record: its restart it does)
    recorded = []
    for f in day.files:
        from storage.mcap_io import read_decoded

        try:
            recorded += [(m.kind, m.channel) for t, _lt, m in read_decoded(f) if t.endswith("/event/supervisor")]
        except Exception:  # the file the recorder was killed in: cut off
            continue
    for name in ("recorder", "controller", "valve", "sensors"):
        assert (pb.NODE_RESTARTED, name) in recorded, recorded


def test_the_recordings_accounting_shows_the_gaps(day: SimpleNamespace) -> None:
    first, *rest = day.files
    assert not describe(first).finalised  # the file the recorder was killed in: cut off, recoverable
    assert rest and all(describe(f).finalised for f in rest)
    acc = read_metadata(rest[-1])[META_ACCOUNTING]
    fields = {k: dict(kv.split("=") for kv in v.split(",")) for k, v in acc.items()}
    # the controller's and the sensors' outages are silences of their keys; the sensors' a publisher restart
    for key in ("derived/state", "control/valve", "pots/data", "pins/data"):
        f = fields[f"tlog/{TRACTOR}/{key}"]
        assert int(f["stalls"]) >= 1 and int(f["stalled_ms"]) >= 1000, (key, f)
    assert int(fields[f"tlog/{TRACTOR}/pots/data"]["restarts"]) == 1
    assert "restarted" in day.text and "nodes: recorder restarted 1 time(s)" in day.text


def test_the_valve_hands_back_when_the_controller_dies_and_waits_for_the_operator(day: SimpleNamespace) -> None:
    o = day.outcome["controller"]
    (t_fb, _k, text), *_ = o["fallback"]
    assert "no valve command for 200 ms" in text
    assert t_fb - o["t_kill"] < 3.0
    assert "re-enable refused" in o["refused"][0][2]
    # from the fallback to the operator's enable, nothing drove the valve but the hand-back
    between = [a for t, a in day.w.drive if t_fb < t < o["t_enable"]]
    assert between == [] or not any(between)
    assert o["t_enable"] > o["t_back"]  # the controller was back, its commands not taken, until the enable
    (_t, _k, etext), *_ = o["engaged"]
    assert "operator re-enabled" in etext and "not applied while handed back" in etext
    assert int(etext.split("; ")[1].split()[0]) > 0  # commands came and were not applied


def test_a_valve_node_restarted_mid_session_starts_handed_back(day: SimpleNamespace) -> None:
    o = day.outcome["valve"]
    # the restarted valve waited for the operator too
    assert o["engaged"]
    between = [a for t, a in day.w.drive if o["t_back"] < t < o["t_enable"]]
    assert not any(between)
