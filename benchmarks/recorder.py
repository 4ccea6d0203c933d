"""Recorder benchmarks: ingest through Zenoh into MCAP, the writers, bytes on disk, memory.

    .venv/bin/python benchmarks/recorder.py [--json] [--quick]

The messages are a simulated session's own (every chain in 10-sample
blocks, fuel, GNSS, valve commands, derived state, events), made as ``tlog
record`` makes them (``logger.offline.simfile``): an hour (30 s with
--quick).

Figures:
- ingest_msg_s: the recorder as ``tlog record`` runs it (Zenoh FIFO ->
  schema check -> accounting -> tlog's writer, zstd level 1, fdatasync every
  half second) in this process, fed by a publisher in another process that
  puts the session's messages as fast as it can for INGEST_S seconds
  (reliable and blocking: a full FIFO holds the publisher back). The figure
  is messages written over the time from the first receipt to the last
  write; ingest_lost (sent - written) must be 0. Target >= 100,000 msg/s.
- ingest_zstd3_msg_s and ingest_mcap_writer_zstd3_msg_s: the same ingest
  run twice more, like for like: the recorder writing through tlog's writer
  and through the ``mcap`` package's Writer (behind the same sink
  interface), both zstd at that Writer's level 3, neither syncing; their
  ratio ingest_over_mcap_writer.
- tlog_writer_msg_s and mcap_writer_msg_s: the two writers alone on the same
  messages into files in the same folder, both zstd level 3, 1 MiB chunks;
  their ratio tlog_writer_over_mcap_writer.
- bytes_per_channel_sample: the session file's size over the tlog channel
  samples it holds (raw code and calibrated value each), controller outputs
  included. Target <= 8.
- recorder_rss_*: ``tlog node recorder`` in a process of its own, fed a
  30-minute simulated session (30 s with --quick) at 50,000 msg/s: its
  resident memory after the first tenth and at the end, the growth between
  and the spread (max - min) over the rest. Target: flat within 10 %.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import psutil

import schemas

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import parse, report, simulated_recording

from logger.runtime import bus
from logger.runtime.clock import UtcClock
from logger.runtime.recorder import Recorder, RecorderNode, route_for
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


def child_publisher(path: str, endpoint: str, limit: int) -> None:
    """Puts the recording's messages on command: 'SECONDS' per line on stdin,
    as fast as it can for that long (cycling through the file)."""
    msgs = load_messages(Path(path))[:limit]
    s = bus.open_session(bus.BusConfig(connect=(endpoint,)))
    pubs = {k: bus.sensor_publisher(s, k) for k in {m[0] for m in msgs}}
    plan = [(pubs[k].put, p) for k, p, _t in msgs]
    print("ready", flush=True)
    for line in sys.stdin:
        seconds = float(line.split()[0])
        t0 = time.perf_counter()
        n = 0
        while time.perf_counter() - t0 < seconds:
            for put, payload in plan[n % len(plan) : n % len(plan) + 500]:
                put(payload)
                n += 1
        dt = time.perf_counter() - t0
        print(json.dumps({"sent": n, "elapsed_s": dt}), flush=True)
    s.close()


class McapLibSink:
    """The ``mcap`` package's Writer behind the recorder's sink interface
    (what ``SplitMcapSink`` offers the recorder: write, tick, close, the
    open/close hooks), for the like-for-like ingest."""

    def __init__(self, path: Path) -> None:
        from mcap.writer import Writer

        self._fh = open(path, "wb")  # noqa: SIM115 - closed in close()
        self._w = Writer(self._fh)  # zstd (the module's default level, 3), 1 MiB chunks
        self._w.start("tlog", "mcap-writer")
        self._sid = self._w.register_schema("tlog.v1", schemas.ENCODING, schemas.file_descriptor_set())
        self._cids: dict[str, int] = {}
        self.files = [path]
        self.stop_reason: str | None = None
        self.writer = None
        self.on_open: Any = None
        self.on_close: Any = None

    def write(self, topic: str, type_name: str, data: bytes, log_ns: int, pub_ns: int, sequence: int = 0) -> None:
        cid = self._cids.get(topic)
        if cid is None:
            cid = self._cids[topic] = self._w.register_channel(topic, schemas.ENCODING, self._sid)
        self._w.add_message(cid, log_ns, data, pub_ns, sequence)

    def tick(self, now_ns: int) -> None:
        pass

    def close(self) -> None:
        self._w.finish()
        self._fh.close()


def _type_names(msgs: list[tuple[str, bytes, int]]) -> dict[str, str]:
    out = {}
    for k, _p, _t in msgs:
        if k not in out:
            cls, _stamp = route_for(TRACTOR, k)
            out[k] = cls.DESCRIPTOR.full_name if cls is not None else ""
    return out


def writer_rates(msgs: list[tuple[str, bytes, int]], work: Path) -> tuple[float, float]:
    """(tlog McapWriter, mcap Writer) messages/s on the same messages, both into
    files in ``work``, zstd level 3, 1 MiB chunks; best of two runs each."""
    from mcap.writer import Writer

    types = _type_names(msgs)
    fds = schemas.file_descriptor_set()

    def mcap_lib() -> None:
        with open(work / "lib.mcap", "wb") as fh:
            w = Writer(fh)
            w.start("tlog", "bench")
            sid = w.register_schema("tlog.v1", schemas.ENCODING, fds)
            cids: dict[str, int] = {}
            for k, p, t in msgs:
                c = cids.get(k)
                if c is None:
                    c = cids[k] = w.register_channel(k, schemas.ENCODING, sid)
                w.add_message(c, t, p, t)
            w.finish()

    def ours() -> None:
        with McapWriter(work / "tlog.mcap", level=3, fsync=False, schema_for=schemas.schema_for) as w:
            for k, p, t in msgs:
                w.write(k, types[k], p, t, t)

    best = {"ours": 0.0, "lib": 0.0}
    for _ in range(2):
        for name, fn in (("ours", ours), ("lib", mcap_lib)):
            t = time.perf_counter()
            fn()
            best[name] = max(best[name], len(msgs) / (time.perf_counter() - t))
    return best["ours"], best["lib"]


def ingest(path: Path, seconds: float, limit: int, sinks: list[tuple[str, Any]]) -> dict[str, dict[str, float]]:
    """For each (name, make sink): the recorder on that sink, fed as fast as the publisher can for ``seconds``."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    s = bus.open_session(bus.BusConfig(listen=(endpoint,)))
    child = subprocess.Popen(
        [sys.executable, __file__, "--child-publisher", str(path), endpoint, str(limit)],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
    )
    assert child.stdout is not None and child.stdin is not None
    assert child.stdout.readline().strip() == "ready"
    out: dict[str, dict[str, float]] = {}
    try:
        for name, make in sinks:
            sink = make()
            rec = Recorder(TRACTOR, sink)
            if isinstance(sink, SplitMcapSink):
                sink.open(time.time_ns())
            node = RecorderNode(s, rec, UtcClock()).start()
            time.sleep(0.5)  # the subscription reaches the publisher
            marks: list[tuple[float, int]] = []
            stop = threading.Event()

            def watch(rec: Recorder = rec, marks: list[tuple[float, int]] = marks, stop: threading.Event = stop) -> None:  # noqa: E501
                while not stop.is_set():
                    marks.append((time.perf_counter(), rec.totals().written))
                    time.sleep(0.005)

            th = threading.Thread(target=watch, daemon=True)
            th.start()
            child.stdin.write(f"{seconds}\n")
            child.stdin.flush()
            res = json.loads(child.stdout.readline())
            t_sent = time.perf_counter()
            while rec.totals().written < res["sent"] and time.perf_counter() - t_sent < 20:
                time.sleep(0.005)
            stop.set()
            th.join()
            written = rec.totals().written
            first = next((t for t, w in marks if w > 0), marks[0][0])
            done = next((t for t, w in marks if w >= res["sent"]), marks[-1][0])
            node.stop()
            out[name] = {
                "msg_s": written / max(done - first, 1e-9),
                "sent": res["sent"],
                "written": written,
                "lost": res["sent"] - written,
                "publisher_msg_s": res["sent"] / res["elapsed_s"],
                "drain_s": done - t_sent,
            }
    finally:
        child.stdin.close()
        child.wait(10)
        s.close()
    return out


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
    work = Path(tempfile.mkdtemp(prefix="tlog-bench-"))
    dur = 30.0 if quick else 3600.0
    summ, gen_s, samples = simulated_recording(dur)
    session = summ.files[0]
    bytes_per_sample = summ.bytes_on_disk / samples
    msgs = load_messages(session)
    n_writer = 100_000 if quick else 300_000
    ours, lib = writer_rates(msgs[:n_writer], work)
    del msgs
    seconds = 1.5 if quick else 6.0
    wopts = WriterOptions(schema_for=schemas.schema_for)  # as tlog record: zstd 1, fdatasync
    like = WriterOptions(level=3, fsync=False, schema_for=schemas.schema_for)
    runs = ingest(
        session,
        seconds,
        200_000,
        [
            ("tlog", lambda: SplitMcapSink(work / "ingest", "tlog", wopts)),
            ("tlog_zstd3", lambda: SplitMcapSink(work / "like", "tlog", like)),
            ("mcap_writer_zstd3", lambda: McapLibSink(work / "lib-ingest.mcap")),
        ],
    )
    mem = memory_run(session, 30.0 if quick else 1800.0, work)
    best = runs["tlog"]["msg_s"]
    lost = sum(r["lost"] for r in runs.values())
    ratio = runs["tlog_zstd3"]["msg_s"] / runs["mcap_writer_zstd3"]["msg_s"]
    figures = [
        ("ingest_msg_s", best, ">= 100000", "ok" if best >= 100_000 and not runs["tlog"]["lost"] else "MISS"),
        ("ingest_lost", float(runs["tlog"]["lost"]), "= 0", "ok" if not runs["tlog"]["lost"] else "MISS"),
        ("ingest_publisher_msg_s", runs["tlog"]["publisher_msg_s"], "", ""),
        ("ingest_zstd3_msg_s", runs["tlog_zstd3"]["msg_s"], "", ""),
        ("ingest_mcap_writer_zstd3_msg_s", runs["mcap_writer_zstd3"]["msg_s"], "", ""),
        ("ingest_over_mcap_writer", ratio, ">= 0.5", "ok" if ratio >= 0.5 else "MISS"),
        ("ingest_lost_all_runs", float(lost), "= 0", "ok" if not lost else "MISS"),
        ("tlog_writer_msg_s", ours, "", ""),
        ("mcap_writer_msg_s", lib, "", ""),
        ("tlog_writer_over_mcap_writer", ours / lib, "", ""),
        ("bytes_per_channel_sample", bytes_per_sample, "<= 8", "ok" if bytes_per_sample <= 8 else "MISS"),
        ("session_simulated_s", dur, "", ""),
        ("session_generation_s", gen_s, "", "(0: cached)"),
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
        d: dict[str, Any] = {k: v for k, v, _a, _b in figures}
        d["ingest_runs"] = runs
        print(json.dumps(d))
        return
    report("recorder", figures, False)
    print("  ingest runs (written/sent, publisher's rate, drain after its last put):")
    for name, r in runs.items():
        print(
            f"    {name:<18} {r['msg_s']:>9.0f} msg/s  {r['written']:.0f}/{r['sent']:.0f}"
            f"  publisher {r['publisher_msg_s']:>9.0f} msg/s  drain {r['drain_s']:.3f} s"
        )


if __name__ == "__main__":
    if len(sys.argv) > 1 and sys.argv[1] == "--child-publisher":
        child_publisher(sys.argv[2], sys.argv[3], int(sys.argv[4]))
    else:
        main()
    os._exit(0)
