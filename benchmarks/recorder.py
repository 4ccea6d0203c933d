"""Recorder benchmarks: ingest through Zenoh into MCAP, bytes on disk, memory.

    .venv/bin/python benchmarks/recorder.py [--json] [--quick]

The messages are a simulated session's own (every chain in 10-sample
blocks, fuel, GNSS, valve commands, derived state, events), made by
``logger.offline.simfile`` and written by the recorder into an MCAP file first.

Figures:
- ingest_sustained_msg_s: the highest offered rate, rising step by step, at
  which a publisher in another process got every message out on time and the
  recorder (in this process: Zenoh FIFO -> schema check -> accounting -> zstd
  MCAP with fdatasync) wrote every one without a backlog (all written within
  0.5 s of the last put). Target >= 100,000 msg/s.
- raw_mcap_writer_msg_s: the ``mcap`` package's Writer on the same messages in
  the same run (no bus, no checks); ingest_over_raw_mcap: the ratio. Target
  >= 0.5. tlog_writer_msg_s: tlog's own writer alone, for comparison.
- bytes_per_channel_sample: the file's size over the tlog channel samples it
  holds (raw code and calibrated value each), controller outputs included,
  for a simulated hour (5 minutes with --quick). Target <= 8.
- recorder_rss_*: ``tlog node recorder`` in a process of its own, fed a
  30-minute simulated session (1 minute with --quick) at 50,000 msg/s: its
  resident memory after the first tenth and at the end, the growth between
  and the spread (max - min) over the rest. Target: flat within 10 %.
"""

from __future__ import annotations

import io
import json
import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import psutil

import schemas

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import parse, report

from logger.offline.simfile import write_simulated_recording
from logger.runtime import bus
from logger.runtime.record import RecordOptions
from logger.runtime.recorder import Recorder, RecorderNode
from processing.config import load_preset
from processing.simulator import FieldSpec, SimSpec
from storage.mcap_io import McapWriter, WriterOptions
from storage.mcap_scan import ScanReport, scan
from storage.recording import SplitMcapSink

TRACTOR = "mf8480"
TLOG = Path(sys.prefix) / "bin" / "tlog"


def free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def load_messages(path: Path) -> list[tuple[str, bytes, int]]:
    """(key, payload, log time) of every message of a recording."""
    rep = ScanReport(str(path))
    msgs = list(scan(path, rep))
    topics = {cid: c.topic for cid, c in rep.channels.items()}
    return [(topics[m.channel_id], m.data, m.log_time_ns) for m in msgs]


def child_publisher(path: str, endpoint: str) -> None:
    """Publishes the recording's messages on command: 'RATE SECONDS' per line
    on stdin (RATE 0: as fast as possible, the whole file once)."""
    msgs = load_messages(Path(path))
    s = bus.open_session(bus.BusConfig(connect=(endpoint,)))
    pubs = {k: bus.sensor_publisher(s, k) for k in {m[0] for m in msgs}}
    plan = [(pubs[k].put, p) for k, p, _t in msgs]
    print("ready", flush=True)
    for line in sys.stdin:
        rate, seconds = float(line.split()[0]), float(line.split()[1])
        n = len(plan) if rate == 0 else int(rate * seconds)
        batch = 200
        t0 = time.perf_counter()
        i, size = 0, len(plan)
        while i < n:
            j = i % size
            k = min(batch, n - i, size - j)
            for put, payload in plan[j : j + k]:
                put(payload)
            i += k
            if rate:
                due = t0 + i / rate
                d = due - time.perf_counter()
                if d > 0:
                    time.sleep(d)
        dt = time.perf_counter() - t0
        print(json.dumps({"sent": n, "elapsed_s": dt}), flush=True)
    s.close()


def raw_writer_rates(msgs: list[tuple[str, bytes, int]]) -> tuple[float, float]:
    """(mcap package Writer, tlog McapWriter) messages/s on the same messages."""
    from mcap.writer import Writer

    import schemas

    def mcap_lib() -> None:
        w = Writer(io.BytesIO())
        w.start("tlog", "bench")
        sid = w.register_schema("tlog", schemas.ENCODING, schemas.file_descriptor_set())
        cids: dict[str, int] = {}
        for k, p, t in msgs:
            c = cids.get(k)
            if c is None:
                c = cids[k] = w.register_channel(k, schemas.ENCODING, sid)
            w.add_message(c, t, p, t)
        w.finish()

    def ours() -> None:
        with (
            tempfile.TemporaryDirectory() as d,
            McapWriter(Path(d) / "x.mcap", fsync=False, schema_for=schemas.schema_for) as w,
        ):
            for k, p, t in msgs:
                w.write(k, "tlog.v1.DraughtPins", p, t, t)

    out = []
    for fn in (mcap_lib, ours):
        t = time.perf_counter()
        fn()
        out.append(len(msgs) / (time.perf_counter() - t))
    return out[0], out[1]


def ingest_ramp(path: Path, rates: list[float], seconds: float, work: Path) -> tuple[float, list[dict[str, float]]]:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    s = bus.open_session(bus.BusConfig(listen=(endpoint,)))
    sink = SplitMcapSink(work / "ingest", "bench", WriterOptions(fsync=True, schema_for=schemas.schema_for))
    rec = Recorder(TRACTOR, sink)
    sink.open(time.time_ns())
    from logger.runtime.clock import UtcClock

    node = RecorderNode(s, rec, UtcClock()).start()
    child = subprocess.Popen(
        [sys.executable, __file__, "--child-publisher", str(path), endpoint],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
    )
    assert child.stdout is not None and child.stdin is not None
    assert child.stdout.readline().strip() == "ready"
    time.sleep(0.5)  # the child's publications reach this session
    rows = []
    best = 0.0
    try:
        for rate in rates:
            before = rec.totals().written
            child.stdin.write(f"{rate} {seconds}\n")
            child.stdin.flush()
            res = json.loads(child.stdout.readline())
            t_end = time.perf_counter()
            want = before + res["sent"]
            while rec.totals().written < want and time.perf_counter() - t_end < 10:
                time.sleep(0.005)
            lag = time.perf_counter() - t_end
            got = rec.totals().written - before
            achieved = res["sent"] / res["elapsed_s"]
            # kept up: everything written within 0.1 s of the last put, at >= 97 % of the offered rate
            recorded = got / (res["elapsed_s"] + max(0.0, lag - 0.1))
            ok = got == res["sent"] and achieved >= 0.97 * rate and recorded >= 0.97 * rate
            rows.append(
                {
                    "offered_msg_s": rate,
                    "achieved_msg_s": achieved,
                    "recorded_msg_s": recorded,
                    "written": got,
                    "sent": res["sent"],
                    "drain_s": lag,
                    "ok": ok,
                }
            )
            if ok:
                best = rate
            elif len(rows) >= 2 and not rows[-2]["ok"]:
                break
    finally:
        child.stdin.close()
        child.wait(10)
        node.stop()
        s.close()
    return best, rows


def memory_run(path: Path, until_s: float, work: Path, rate_msg_s: float = 50_000.0) -> dict[str, float]:
    """``tlog node recorder`` fed the session's first ``until_s`` seconds at ``rate_msg_s``."""
    msgs = load_messages(path)
    t0 = msgs[0][2]
    msgs = [m for m in msgs if m[2] - t0 < until_s * 1e9]
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    s = bus.open_session(bus.BusConfig(listen=(endpoint,)))
    pubs = {k: bus.sensor_publisher(s, k) for k in {m[0] for m in msgs}}
    ready = work / "mem-ready"
    p = subprocess.Popen(
        [
            str(TLOG),
            "node",
            "recorder",
            "--connect",
            endpoint,
            "--tractor",
            TRACTOR,
            "--out",
            str(work / "mem"),
            "--ready-file",
            str(ready),
            "--min-free",
            "0",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    while not ready.exists():
        time.sleep(0.05)
    time.sleep(0.5)
    proc = psutil.Process(p.pid)
    samples: list[tuple[float, float]] = []
    stop = threading.Event()

    def sample() -> None:
        while not stop.is_set():
            samples.append((time.perf_counter(), proc.memory_info().rss / 2**20))
            time.sleep(0.1)

    th = threading.Thread(target=sample, daemon=True)
    t_start = time.perf_counter()
    th.start()
    n = len(msgs)
    marks = []
    for i, (k, payload, _t) in enumerate(msgs):
        pubs[k].put(payload)
        if i % (n // 10) == 0:
            marks.append(time.perf_counter())
        if i % 500 == 0:  # paced below what the recorder sustains, so its queue does not fill
            d = t_start + i / rate_msg_s - time.perf_counter()
            if d > 0:
                time.sleep(d)
    t_pub = time.perf_counter()
    time.sleep(1.0)
    stop.set()
    th.join()
    p.terminate()
    p.communicate(timeout=60)
    s.close()
    after_tenth = [r for t, r in samples if t >= marks[1]] if len(marks) > 1 else [r for _t, r in samples]
    start, end = after_tenth[0], after_tenth[-1]
    return {
        "recorder_rss_after_tenth_mib": start,
        "recorder_rss_end_mib": end,
        "recorder_rss_max_mib": max(after_tenth),
        "recorder_rss_growth_pct": 100 * (end - start) / start,
        "recorder_rss_spread_pct": 100 * (max(after_tenth) - min(after_tenth)) / min(after_tenth),
        "memory_session_messages": float(n),
        "memory_session_rate_msg_s": n / (t_pub - t_start),
    }


def main() -> None:
    args = parse(__doc__.splitlines()[0])
    quick = args.quick
    cfg = load_preset("mf8480")
    hour_s = 300.0 if quick else 3600.0
    work = Path(tempfile.mkdtemp(prefix="tlog-bench-"))
    samples = [0]

    def count(m) -> None:  # type: ignore[no-untyped-def]
        samples[0] += m.channel_samples

    t = time.perf_counter()
    dur = 60.0 if quick else hour_s
    summ = write_simulated_recording(
        cfg,
        SimSpec(seed=1, field=FieldSpec(passes=24)),  # 24 passes of 200 m: over an hour of work
        dur,
        RecordOptions(work / "session", writer=WriterOptions(schema_for=schemas.schema_for), min_free_bytes=0),
        TRACTOR,
        messages=count,
    )
    gen_s = time.perf_counter() - t
    session = summ.files[0]
    bytes_per_sample = summ.bytes_on_disk / samples[0]
    msgs = load_messages(session)
    raw_mcap, ours = raw_writer_rates(msgs[:200_000])
    del msgs
    steps = [50, 70, 85, 100, 120] if quick else [25, 50, 60, 70, 80, 90, 100, 110, 125, 150, 200]
    rates = [1000.0 * k for k in steps]
    best, rows = ingest_ramp(session, rates, 1.5 if quick else 4.0, work)
    mem = memory_run(session, 60.0 if quick else 1800.0, work)
    figures = [
        ("ingest_sustained_msg_s", best, ">= 100000", "ok" if best >= 100_000 else "MISS"),
        ("ingest_max_recorded_msg_s", max(r["recorded_msg_s"] for r in rows), "", ""),
        ("raw_mcap_writer_msg_s", raw_mcap, "", ""),
        ("tlog_writer_msg_s", ours, "", ""),
        ("ingest_over_raw_mcap", best / raw_mcap, ">= 0.5", "ok" if best / raw_mcap >= 0.5 else "MISS"),
        ("bytes_per_channel_sample", bytes_per_sample, "<= 8", "ok" if bytes_per_sample <= 8 else "MISS"),
        ("session_simulated_s", dur, "", ""),
        ("session_generation_s", gen_s, "", ""),
    ]
    g = mem["recorder_rss_growth_pct"]
    figures += [
        (
            k,
            v,
            "<= 10" if k == "recorder_rss_growth_pct" else "",
            ("ok" if g <= 10 else "MISS") if k == "recorder_rss_growth_pct" else "",
        )
        for k, v in mem.items()
    ]
    import shutil

    shutil.rmtree(work, ignore_errors=True)
    if args.json:
        d = {k: v for k, v, _a, _b in figures}
        d["ingest_steps"] = rows  # type: ignore[assignment]
        print(json.dumps(d))
        return
    report("recorder", figures, False)
    print("  ingest steps (offered -> achieved, written/sent, drain):")
    for r in rows:
        print(
            f"    {r['offered_msg_s']:>9.0f} -> sent {r['achieved_msg_s']:>9.0f}, recorded {r['recorded_msg_s']:>9.0f}"
            f" msg/s  {r['written']:.0f}/{r['sent']:.0f}  drain {r['drain_s']:.3f} s"
            f"  {'ok' if r['ok'] else 'backlog or loss'}"
        )


if __name__ == "__main__":
    if len(sys.argv) > 1 and sys.argv[1] == "--child-publisher":
        child_publisher(sys.argv[2], sys.argv[3])
    else:
        main()
    os._exit(0)
