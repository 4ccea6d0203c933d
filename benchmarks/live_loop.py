"""Live-loop benchmarks across processes on loopback.

    .venv/bin/python benchmarks/live_loop.py [--json] [--quick]

Figures:
- latency_p50_us / latency_p99_us: a potentiometer block (10 samples, the
  control chain) published here -> the valve command it produced, received
  here, with the controller in a process of its own (`tlog node controller`).
  Over >= 10,000 commands (1,500 with --quick), one block at a time (publish,
  wait for its command, pause 3 ms), so the figure is latency, not queueing.
- bare_rtt_p50_us / bare_rtt_p99_us: a bare Zenoh round trip to an echo in
  another process, in the same run, paced the same way. Target: latency p99 <= 1 ms and within 2x
  of the bare round trip (latency_p99_over_rtt_p99).
- controller_cpu_share_pct: the controller process's CPU time over wall time
  while every chain is published at its real rate (1 kHz chains in 10 ms
  blocks, fuel, GNSS). Target <= 25 % of one core.
"""

from __future__ import annotations

import os
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import psutil

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import parse, report

import schemas
from logger.runtime import bus
from processing.closedloop import calibrators, to_block
from processing.config import load_preset
from processing.kinematics import alpha_for_depth_deg
from processing.simrig import SimRig
from processing.simulator import FieldSpec, HitchSpec, SimSpec
from schemas import pb
from schemas.codec import block_to_msg

TRACTOR = "bench"
#: pause between round trips, the same for the bare round trip and the control path: both wake from idle
GAP_S = 0.003
TLOG = Path(sys.prefix) / "bin" / "tlog"

ECHO = """
import sys, time, zenoh, json
c = zenoh.Config()
c.insert_json5("mode", '"peer"'); c.insert_json5("scouting/multicast/enabled", "false")
c.insert_json5("connect/endpoints", json.dumps([sys.argv[1]]))
s = zenoh.open(c)
pub = s.declare_publisher("bench/pong", express=True)
sub = s.declare_subscriber("bench/ping", lambda x: pub.put(x.payload.to_bytes()))
print("ready", flush=True)
sys.stdin.read()
"""


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def percentile(xs: list[float], q: float) -> float:
    xs = sorted(xs)
    return xs[min(len(xs) - 1, int(q * len(xs)))]


def blocks(seconds: float) -> list[tuple[str, bytes, int]]:
    """(chain, payload, t0_ns) of a simulated run in work."""
    cfg = load_preset("mf8480")
    spec = SimSpec(
        seed=1, field=FieldSpec(passes=1, length_m=400), hitch=HitchSpec("position", alpha_for_depth_deg(400.0) - 2)
    )
    rig = SimRig(cfg, spec)
    cals = calibrators(cfg, TRACTOR)
    gseq = [0]
    out = []
    while rig.t_ns < seconds * 1e9:
        _t, raws = rig.advance()
        for r in raws:
            b = to_block(r, cals, gseq)
            b.tractor = TRACTOR
            out.append((b.chain, schemas.encode(block_to_msg(b)), b.t_end_ns))
    return out


def start_controller(endpoint: str) -> subprocess.Popen[str]:
    ready = Path(tempfile.mkdtemp()) / "ready"
    p = subprocess.Popen(
        [str(TLOG), "node", "controller", "--listen", endpoint, "--tractor", TRACTOR, "--ready-file", str(ready)],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    deadline = time.monotonic() + 60
    while not ready.exists():
        if p.poll() is not None or time.monotonic() > deadline:
            raise SystemExit(f"controller did not start: {p.stdout.read() if p.stdout else ''}")
        time.sleep(0.05)
    return p


def bare_rtt(endpoint: str, n: int) -> list[float]:
    listen = bus.open_session(bus.BusConfig(listen=(endpoint,)))
    echo = subprocess.Popen(
        [sys.executable, "-c", ECHO, endpoint], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True
    )
    assert echo.stdout is not None and echo.stdout.readline().strip() == "ready"
    got = threading.Event()
    box: dict[str, int] = {}

    def on(_s: object) -> None:
        box["t"] = time.perf_counter_ns()
        got.set()

    sub = listen.declare_subscriber("bench/pong", on)
    ping = listen.declare_publisher("bench/ping", express=True)
    time.sleep(0.5)
    out = []
    for _ in range(n + 200):
        got.clear()
        t = time.perf_counter_ns()
        ping.put(b"x" * 200)
        if got.wait(1.0):
            out.append((box["t"] - t) / 1000)
        elif not out:
            break  # the echo is not answering at all
        time.sleep(GAP_S)
    sub.undeclare()
    ping.undeclare()
    listen.close()
    echo.kill()
    echo.wait(5)
    if len(out) < n:
        raise SystemExit(f"bare round trip: only {len(out)} of {n + 200} pings answered")
    return out[200:]


def latency(endpoint: str, data: list[tuple[str, bytes, int]], n: int) -> list[float]:
    """One control-chain block at a time: publish, wait for its command."""
    s = bus.open_session(bus.BusConfig(connect=(endpoint,)))
    pub = bus.sensor_publisher(s, bus.chain_key(TRACTOR, "pots"))
    got = threading.Event()
    box: dict[str, int] = {"want": -1, "t": 0}

    def on(sample: object) -> None:
        t = time.perf_counter_ns()
        cmd = schemas.decode(pb.ValveCommand, sample.payload.to_bytes())  # type: ignore[attr-defined]
        if cmd.input_t_ns == box["want"]:
            box["t"] = t
            got.set()

    sub = s.declare_subscriber(bus.valve_key(TRACTOR), on)
    time.sleep(0.5)
    lat: list[float] = []
    pots = [d for d in data if d[0] == "pots"]
    for _c, payload, t_end in pots[: n + 100]:
        got.clear()
        box["want"] = t_end
        t0 = time.perf_counter_ns()
        pub.put(payload)
        if got.wait(1.0):
            lat.append((box["t"] - t0) / 1000)
        time.sleep(GAP_S)
    sub.undeclare()
    pub.undeclare()
    s.close()
    return lat[100:]


def cpu_share(endpoint: str, data: list[tuple[str, bytes, int]], seconds: float, pid: int) -> float:
    s = bus.open_session(bus.BusConfig(connect=(endpoint,)))
    pubs = {c: bus.sensor_publisher(s, bus.chain_key(TRACTOR, c)) for c in schemas.CHAIN_TYPES}
    time.sleep(0.5)
    proc = psutil.Process(pid)
    c0 = proc.cpu_times()
    t_start = time.perf_counter()
    t_data0 = data[0][2]
    for chain, payload, t_end in data:
        rel = (t_end - t_data0) / 1e9
        if rel > seconds:
            break
        due = t_start + rel
        now = time.perf_counter()
        if due > now:
            time.sleep(due - now)
        pubs[chain].put(payload)
    wall = time.perf_counter() - t_start
    c1 = proc.cpu_times()
    for p in pubs.values():
        p.undeclare()
    s.close()
    return 100.0 * ((c1.user - c0.user) + (c1.system - c0.system)) / wall


def main() -> None:
    args = parse(__doc__ or "")
    n = 1_500 if args.quick else 10_000
    cpu_s = 4.0 if args.quick else 20.0
    data = blocks(max(n / 100 + 2, cpu_s + 1))
    rtt_ep = f"tcp/127.0.0.1:{free_port()}"
    rtt = bare_rtt(rtt_ep, n)
    ep = f"tcp/127.0.0.1:{free_port()}"
    ctl = start_controller(ep)
    try:
        lat = latency(ep, data, n)
        share = cpu_share(ep, data, cpu_s, ctl.pid)
    finally:
        ctl.send_signal(signal.SIGTERM)
        ctl.communicate(timeout=20)
    p50, p99 = percentile(lat, 0.5), percentile(lat, 0.99)
    r50, r99 = percentile(rtt, 0.5), percentile(rtt, 0.99)
    rows = [
        ("latency_commands", float(len(lat)), f">= {n}", "PASS" if len(lat) >= n * 0.99 else "MISS"),
        ("latency_p50_us", p50, "", ""),
        ("latency_p99_us", p99, "<= 1000", "PASS" if p99 <= 1000 else "MISS"),
        ("bare_rtt_p50_us", r50, "", ""),
        ("bare_rtt_p99_us", r99, "", ""),
        ("latency_p99_over_rtt_p99", p99 / r99, "<= 2", "PASS" if p99 / r99 <= 2 else "MISS"),
        ("latency_p50_over_rtt_p50", p50 / r50, "", ""),
        ("controller_cpu_share_pct", share, "<= 25", "PASS" if share <= 25 else "MISS"),
        ("mean_latency_us", statistics.fmean(lat), "", ""),
    ]
    report(f"tlog live loop across processes (pid {os.getpid()})", rows, args.json)


if __name__ == "__main__":
    main()
