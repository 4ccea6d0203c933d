"""Replay, verification and viewer benchmarks on a simulated recording.

    .venv/bin/python benchmarks/replay.py [--json] [--quick]

The recording is a simulated hour at 1 kHz (one minute with --quick) made
as ``tlog record`` makes it (``logger.offline.simfile``: every chain in its
configured blocks, the controller's outputs from those blocks in that order).

Figures:
- verify_x_real_time: `tlog verify`'s work (every sensor message decoded and
  fed to the controller, outputs encoded and compared) as a multiple of the
  recording's duration. Target >= 100. verify_diverging: messages that did
  not agree (target 0: the file verifies clean), verify_compared: those
  compared. verify_reference_codec_*: the same on the plain-Python codec
  (``TLOG_PURE_CODEC=1``'s path), in the same process, and the compiled
  codec's speed over it.
- replay_max_msg_s: `tlog replay --max` publishing rate, with a subscriber
  in another process counting what arrives. Target >= 50,000.
- view_s / view_peak_rss_mib / view_peak_anon_rss_mib: `tlog view --out` on
  the same file in a child process: wall time, peak resident memory, and the
  peak of its anonymous part (without the pages of the memory-mapped MCAP
  file, which the kernel can drop at will). The field has 24 passes of 200 m:
  over an hour of work.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import parse, report, simulated_recording

from logger.offline.replay import Replayer, ReplayOptions
from logger.offline.verify import compare, recompute, recording_config
from logger.runtime import bus
from logger.runtime.clock import WallClock
from schemas import codec


def free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


COUNTER = r"""
import sys, time, json, zenoh
c = zenoh.Config(); c.insert_json5("scouting/multicast/enabled", "false")
c.insert_json5("connect/endpoints", json.dumps([sys.argv[1]]))
s = zenoh.open(c)
sub = s.declare_subscriber("tlog/**", zenoh.handlers.FifoChannel(1 << 16))
h = sub.handler
print("ready", flush=True)
n = 0; last = time.monotonic()
while time.monotonic() - last < 2.0:
    x = h.try_recv()
    if x is None:
        time.sleep(0.001); continue
    n += 1; last = time.monotonic()
print(n, flush=True)
"""


VIEW_CHILD = r"""
import resource, sys, threading, time
from logger.offline.view import write_rrd
anon = [0]
def watch():
    while True:
        for line in open("/proc/self/status"):
            if line.startswith("RssAnon"):
                anon[0] = max(anon[0], int(line.split()[1]))
        time.sleep(0.5)
threading.Thread(target=watch, daemon=True).start()
write_rrd(sys.argv[1], sys.argv[2])
print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss, anon[0])
"""


def main() -> None:
    args = parse(__doc__.splitlines()[0])
    dur = 60.0 if args.quick else 3600.0
    work = Path(tempfile.mkdtemp(prefix="tlog-bench-replay-"))
    try:
        summ, _gen_s, _samples = simulated_recording(dur)
        f = summ.files[0]
        t = time.perf_counter()
        run = recompute(f, recording_config(f))
        compared, diverging, _first = compare(run)
        verify_s = time.perf_counter() - t
        x_real = (run.span_ns / 1e9) / verify_s
        # the same on the plain-Python codec (the compiled one's reference), in this process
        wire, codec._wire = codec._wire, None
        try:
            t = time.perf_counter()
            ref = recompute(f, recording_config(f))
            _ref_compared, ref_diverging, _first = compare(ref)
            ref_s = time.perf_counter() - t
        finally:
            codec._wire = wire
        ref_x_real = (ref.span_ns / 1e9) / ref_s

        endpoint = f"tcp/127.0.0.1:{free_port()}"
        s = bus.open_session(bus.BusConfig(listen=(endpoint,)))
        child = subprocess.Popen([sys.executable, "-c", COUNTER, endpoint], stdout=subprocess.PIPE, text=True)
        assert child.stdout is not None and child.stdout.readline().strip() == "ready"
        time.sleep(0.5)
        until = 60.0 if args.quick else 600.0  # ten minutes of the hour is plenty for a rate
        t = time.perf_counter()
        rs = Replayer(s, [f], ReplayOptions(rate=0, until_s=until), WallClock()).run()
        replay_s = time.perf_counter() - t
        received = int(child.stdout.readline())
        child.wait(10)
        s.close()
        replay_rate = rs.messages / replay_s

        rrd = work / "v.rrd"
        t = time.perf_counter()
        p = subprocess.run(
            [sys.executable, "-c", VIEW_CHILD, str(f), str(rrd)], capture_output=True, text=True, check=True
        )
        view_s = time.perf_counter() - t
        peak_mib, anon_mib = (int(x) / 1024 for x in p.stdout.split()[-2:])
        rows = [
            ("recording_simulated_s", dur, "", ""),
            ("verify_x_real_time", x_real, ">= 100", "ok" if x_real >= 100 else "MISS"),
            ("verify_s", verify_s, "", ""),
            ("verify_compared", float(compared), "", ""),
            ("verify_diverging", float(diverging), "= 0", "ok" if diverging == 0 else "MISS"),
            ("verify_reference_codec_x_real_time", ref_x_real, "", ""),
            ("verify_reference_codec_diverging", float(ref_diverging), "= 0", "ok" if ref_diverging == 0 else "MISS"),
            ("verify_compiled_over_reference", x_real / ref_x_real if wire is not None else 1.0, "", ""),
            ("replay_max_msg_s", replay_rate, ">= 50000", "ok" if replay_rate >= 50_000 else "MISS"),
            ("replay_messages", float(rs.messages), "", ""),
            ("replay_received_by_subscriber", float(received), "", ""),
            ("view_s", view_s, "", ""),
            ("view_peak_rss_mib", peak_mib, "", ""),
            ("view_peak_anon_rss_mib", anon_mib, "", ""),
            ("view_rrd_mib", rrd.stat().st_size / 2**20, "", ""),
            ("recording_mib", f.stat().st_size / 2**20, "", ""),
        ]
        if args.json:
            print(json.dumps({k: v for k, v, _a, _b in rows}))
        else:
            report("replay, verify, view", rows, False)
    finally:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
