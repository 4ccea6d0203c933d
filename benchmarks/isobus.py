"""The 65090 hitch command stream's period, as a tractor ECU in another
process receives it over a python-can bus (tlog's ``tlog_udp`` loopback).

    .venv/bin/python benchmarks/isobus.py [--json] [--quick] [--seconds S] [--realtime PRIO]

tlog's commander claims its address, reads 65033 from a tractor node (a
process of its own: it answers 65033, sends 65093 every 100 ms and stamps
every 65090 frame it receives with its monotonic clock), and streams while a
controller thread applies a command every 10 ms. Default 600 s (--quick 20 s;
the issue's target is for an hour: --seconds 3600). ``--realtime PRIO``
runs the commander's 65090 thread under SCHED_FIFO at PRIO (``[isobus]
realtime_priority``) and the tractor node too (it stands in for an ECU, whose
own timing is hardware's, not a shared machine's); refused, the run says so
in ``scheduling``.

Figures (intervals between successive 65090 frames at the receiver, ms):
- period_mean_ms, period_p01_ms, period_p99_ms, period_min_ms, period_max_ms
- within_10ms_share: the share of intervals within 100 +- 10 ms. Target 1.
- sent_*: the same intervals as the commander sent them (before the bus and
  the receiving process's own scheduling).
- frames, seconds; load_avg_1min_mean and _max: the machine's 1-minute load
  average, read every 10 s during the run; scheduling: the sender's.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import threading
import time
import uuid

import numpy as np

TRACTOR = r"""
import sys, time, can
from logger.runtime.isobus import make_id, parse_id, set_realtime
from logger.runtime.isobus import PGN_REQUEST, PGN_FACILITIES, PGN_HITCH_COMMAND, PGN_HITCH_STATUS
why = set_realtime(int(sys.argv[3])) if int(sys.argv[3]) > 0 else ""
if why:
    print(why, file=sys.stderr, flush=True)
bus = can.Bus(interface="tlog_udp", channel=sys.argv[1])
end = time.monotonic() + float(sys.argv[2])
nxt = time.monotonic()
stamps = []
print("ready", flush=True)
while time.monotonic() < end:
    m = bus.recv(0.002)
    if m is not None:
        pgn, src, dst = parse_id(m.arbitration_id)
        if pgn == PGN_HITCH_COMMAND:
            stamps.append(time.monotonic_ns())
        elif pgn == PGN_REQUEST and int.from_bytes(m.data[:3], "little") == PGN_FACILITIES:
            bus.send(can.Message(arbitration_id=make_id(6, PGN_FACILITIES, 0xF0),
                                 data=bytes([0, 0, 0, 0x80, 0, 0, 0, 0]), is_extended_id=True))
    if time.monotonic() >= nxt:
        nxt += 0.1
        bus.send(can.Message(arbitration_id=make_id(3, PGN_HITCH_STATUS, 0xF0),
                             data=bytes([0x7D, 0x47, 0x7D, 0, 0x7D, 0, 0xFF, 0xFF]), is_extended_id=True))
bus.shutdown()
print(" ".join(map(str, stamps)), flush=True)
"""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--seconds", type=float, default=None)
    ap.add_argument("--realtime", type=int, default=0, help="SCHED_FIFO priority of the sender and the tractor node")
    args = ap.parse_args()
    seconds = args.seconds or (20.0 if args.quick else 600.0)

    import can

    from logger.runtime.isobus import HitchCommander

    ch = f"239.74.163.27:{44000 + uuid.uuid4().int % 1000}"
    p = subprocess.Popen(
        [sys.executable, "-c", TRACTOR, ch, str(seconds + 4.0), str(args.realtime)], stdout=subprocess.PIPE, text=True
    )
    assert p.stdout is not None
    p.stdout.readline()
    bus = can.Bus(interface="tlog_udp", channel=ch)
    cmd = HitchCommander(bus, pct_for_alpha=lambda a: a, realtime_priority=args.realtime)
    cmd.keep_times = True
    stop = threading.Event()
    loads: list[float] = [os.getloadavg()[0]]
    try:
        if not cmd.start():
            raise SystemExit("the tractor node did not offer the hitch command")

        def controller() -> None:
            while not stop.is_set():
                cmd.apply(40.0, True)
                stop.wait(0.01)

        th = threading.Thread(target=controller, daemon=True)
        th.start()
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            time.sleep(min(10.0, max(end - time.monotonic(), 0.0)))
            loads.append(os.getloadavg()[0])
        stop.set()
        th.join()
    finally:
        cmd.close()
        bus.shutdown()
    out, _ = p.communicate(timeout=30)
    stamps = np.array([int(x) for x in out.split()], dtype=np.int64)
    d = np.diff(stamps) / 1e6
    d = d[1:]  # the first interval includes the start
    within = float(np.mean(np.abs(d - 100.0) <= 10.0))
    ds = np.diff(np.array(cmd.sent_ns, dtype=np.int64))[1:] / 1e6  # as sent, before the bus and the receiver
    fig = {
        "seconds": seconds,
        "frames": int(stamps.size),
        "period_mean_ms": float(d.mean()),
        "period_p01_ms": float(np.percentile(d, 1)),
        "period_p99_ms": float(np.percentile(d, 99)),
        "period_min_ms": float(d.min()),
        "period_max_ms": float(d.max()),
        "within_10ms_share": within,
        "sent_within_10ms_share": float(np.mean(np.abs(ds - 100.0) <= 10.0)),
        "sent_p01_ms": float(np.percentile(ds, 1)),
        "sent_p99_ms": float(np.percentile(ds, 99)),
        "sent_max_ms": float(ds.max()),
        "handbacks": cmd.guard.handbacks,
        "load_avg_1min_mean": float(np.mean(loads)),
        "load_avg_1min_max": float(np.max(loads)),
        "scheduling": cmd.scheduling,
    }
    if args.json:
        print(json.dumps(fig))
        return
    print(f"65090 stream, {seconds:.0f} s, received in another process over tlog_udp")
    for k, v in fig.items():
        target = {"within_10ms_share": "1 (100 +- 10 ms)", "sent_within_10ms_share": "1", "handbacks": "0"}.get(k, "")
        shown = f"{v:>12.3f}" if isinstance(v, (int, float)) else f"{v:>12}"
        print(f"  {k:<20} {shown}  {target}")


if __name__ == "__main__":
    main()
