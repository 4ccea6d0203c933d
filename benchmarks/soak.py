"""A day on the tractor at accelerated simulated time: every node's memory, open files and threads.

    .venv/bin/python benchmarks/soak.py [--json] [--quick] [--hours 10] [--stop-hours 1] [--speed 12]

Runs `tlog record --processes` (the product's command: the recorder with its
pass log into SQLite, the controller, the valve side and the simulated
tractor, each a process of its own under the supervisor) over a working day:
``--hours`` of simulated time (default 10) of 400 m passes joined by
headland turns, a lift over an obstacle every fifth pass, an injected fault
(a lifted depth wheel, an open pin, a stuck potentiometer, an encoder
drop-out, a GNSS loss, in turn) every simulated hour, and a stop of
``--stop-hours`` (default 1) at the headland halfway through (lunch, the
implement raised). Every ``--sample-s`` seconds it reads each node's
resident memory, open file descriptors and threads (psutil; the pids from
the supervisor's status file), and the supervising `tlog record` process's
too. After the warm-up (the first simulated hour; --quick: the first 40 %,
and at least the first 12 s of wall time: Zenoh's runtime, tokio, returns a
worker lent at the nodes' start after 10 s idle, so threads drop then)
each figure must stay within 10 % of its value at the end of the warm-up
(target: flat within 10 %; for threads and descriptors at least 2 either
way, as Zenoh's runtime lends and returns a worker).

To fit a day into about an hour of wall time here the day's configuration
runs the 1 kHz chains (pins, links, potentiometers, encoders) and the
control law at 100 Hz (the simulator's own physics stays at 1 kHz), and
gives the valve's watchdog a second instead of 200 ms (a node of a
recording run ten times faster than real time, on a shared machine, can be
held up longer than a tractor's; the watchdog is tested in
tests/logger/runtime/test_node_kills.py). --quick: a 4-minute day with a
one-minute stop, 50 m passes, stopped 20 s after the nodes are up (about
28 s in all on an idle machine) whatever it reached. SIGTERM stops the day early and reports what it reached.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import signal
import sqlite3
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import psutil

PRESET_FAULTS = ("depth_wheel_lift", "pin_open", "pot_stuck", "encoder_dropout", "gnss_loss")
LIMIT_PCT = 10.0
#: wall seconds after the nodes are up before the counts are a node's own: Zenoh's runtime (tokio) keeps a
#: blocking worker it lent at start-up for 10 s idle, then returns it (seen: 1 to 4 threads fewer at 10 s)
IDLE_WORKER_S = 12.0


def day_config(path: Path, watchdog_ms: float = 1000.0) -> Path:
    """The preset with the 1 kHz chains and the control law at 100 Hz, the valve's watchdog given ``watchdog_ms``."""
    text = subprocess.run(
        [sys.executable, "-P", "-m", "logger.cli", "config", "show", "--preset", "mf8480"],
        capture_output=True, text=True, check=True,
    ).stdout  # fmt: skip
    text = re.sub(r"(\[chains\.(pins|links|pots|encoders)\]\nrate_hz = )1000\.0", r"\g<1>100.0", text)
    text = re.sub(r"(\[control\][^\[]*?\nrate_hz = )1000\.0", r"\g<1>100.0", text, flags=re.S)
    text = re.sub(r"^\[valve\]\n", f"[valve]\nwatchdog_ms = {watchdog_ms:g}\n", text, count=1, flags=re.M)
    path.write_text(text)
    return path


def plan(hours: float, stop_h: float, length_m: float, quick: bool) -> tuple[list[str], float]:
    """The day's `tlog record` options and its length in simulated seconds."""
    work_s = (hours - stop_h) * 3600.0
    per_pass = length_m / (5.0 / 3.6) + 17.0 / 1.2  # a pass at 5 km/h, a headland turn at 1.2 m/s
    passes = max(2, round(work_s / per_pass))
    args = ["--passes", str(passes), "--length", f"{length_m:g}", "--stop", f"{passes // 2}:{stop_h * 3600:g}"]
    for k in range(5, passes, 5):
        args += ["--lift", f"{k}:{length_m / 3:g}:4"]
    every = 3600.0 if not quick else 60.0
    t, i = every / 2, 0
    while t < hours * 3600 - every / 2:
        args += ["--fault", f"{PRESET_FAULTS[i % len(PRESET_FAULTS)]}@{t:g}+{3 if not quick else 2}"]
        t, i = t + every, i + 1
    return args, hours * 3600.0


def _sample(pids: dict[str, int]) -> dict[str, tuple[float, int, int]]:
    out = {}
    for name, pid in pids.items():
        try:
            p = psutil.Process(pid)
            with p.oneshot():
                out[name] = (p.memory_info().rss / 2**20, p.num_fds(), p.num_threads())
        except psutil.Error:
            continue
    return out


def _flat(values: list[float], slack: float) -> tuple[float, float, float, bool]:
    """(at the warm-up's end, min, max, within LIMIT_PCT (or ``slack``) of it)."""
    ref = values[0]
    lo, hi = min(values), max(values)
    room = max(ref * LIMIT_PCT / 100.0, slack)
    return ref, lo, hi, (hi - ref) <= room and (ref - lo) <= room


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print one JSON object of figures")
    ap.add_argument("--quick", action="store_true", help="a 4-minute day, ends within 30 s")
    ap.add_argument("--hours", type=float, default=10.0, help="the day, simulated hours")
    ap.add_argument("--stop-hours", type=float, default=1.0, help="the stop at the headland, hours")
    ap.add_argument("--speed", type=float, default=12.0, help="simulated time per wall-clock time")
    ap.add_argument("--sample-s", type=float, default=5.0, help="wall seconds between samples")
    ap.add_argument("--keep", type=Path, default=None, help="record into this folder and keep it")
    ap.add_argument("--series", type=Path, default=None, help="append every sample here as it is taken (JSON lines)")
    a = ap.parse_args()
    hours, stop_h, length, sample_s = a.hours, a.stop_hours, 400.0, a.sample_s
    if a.quick:
        hours, stop_h, length, sample_s = 4 / 60, 1 / 60, 50.0, 0.5
    with tempfile.TemporaryDirectory(prefix="tlog-soak-") as d:
        out = a.keep or Path(d) / "day"
        out.mkdir(parents=True, exist_ok=True)
        cfg = day_config(Path(d) / "day.toml")
        day_args, day_s = plan(hours, stop_h, length, a.quick)
        cmd = [sys.executable, "-P", "-m", "logger.cli", "record", "--processes", "--config", str(cfg),
               "--out", str(out), "--speed", f"{a.speed:g}", "--no-display", "--log-every", "60", "--no-fsync",
               "--no-info", "--min-free", "0", *day_args]  # fmt: skip
        t0 = time.monotonic()
        log = open(Path(d) / "record.log", "w")  # noqa: SIM115 - closed below
        parent = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
        status = out / "nodes" / "status.json"
        series: dict[str, list[tuple[float, float, int, int]]] = {}
        restarts: dict[str, int] = {}
        wall_cap = 20.0 if a.quick else None  # of the day, once every node is up
        t_up: float | None = None
        stopping = []
        signal.signal(signal.SIGTERM, lambda *_: stopping.append(1))  # stop the day, report what it reached
        sink = open(a.series, "a") if a.series is not None else None  # noqa: SIM115 - closed below
        try:
            while parent.poll() is None:
                time.sleep(sample_s)
                try:
                    st = json.loads(status.read_text())
                except (OSError, ValueError):
                    continue
                pids = {s["name"]: s["pid"] for s in st if s["alive"] and s["pid"]}
                if t_up is None:
                    if len(pids) < len(st) or not st:
                        continue
                    t_up = time.monotonic()  # every node up: the day's clock starts
                pids["record"] = parent.pid
                restarts = {s["name"]: s["restarts"] for s in st}
                sim_h = (time.monotonic() - t_up) * a.speed / 3600.0
                for name, (rss, fds, thr) in _sample(pids).items():
                    series.setdefault(name, []).append((sim_h, rss, fds, thr))
                    if sink is not None:
                        sink.write(json.dumps([name, sim_h, rss, fds, thr]) + "\n")
                        sink.flush()
                if stopping or (wall_cap is not None and time.monotonic() - t_up >= wall_cap):
                    parent.send_signal(signal.SIGTERM)
                    break
            parent.wait(120)
        finally:
            if parent.poll() is None:
                os.killpg(parent.pid, signal.SIGKILL)
            log.close()
            if sink is not None:
                sink.close()
        wall_s = time.monotonic() - t0
        text = (Path(d) / "record.log").read_text()
        passes = 0
        db = out / "tlog.sqlite"
        if db.exists():
            with sqlite3.connect(db) as c:
                passes = c.execute("select count(*) from pass").fetchone()[0]
        fallbacks = sum(1 for ln in (out / "nodes" / "valve.log").read_text().splitlines() if "handed back" in ln) \
            if (out / "nodes" / "valve.log").exists() else 0  # fmt: skip
        msgs = re.findall(r"│ total\s+│\s+(\d+)", text)
    if parent.returncode not in (0, -signal.SIGTERM):
        raise SystemExit(f"tlog record failed ({parent.returncode}):\n{text[-3000:]}")
    warm_h = max(1.0 if not a.quick else 0.4 * hours, IDLE_WORKER_S * a.speed / 3600.0)
    rows: list[tuple[str, float, str, str]] = []
    figures: dict[str, Any] = {}
    ok_all = True
    reached_h = max((s[-1][0] for s in series.values() if s), default=0.0)
    for name in ("record", "recorder", "controller", "valve", "sensors"):
        pts = [p for p in series.get(name, []) if p[0] >= warm_h]
        if len(pts) < 2:
            continue
        for i, (what, slack) in enumerate((("rss_mib", 0.0), ("fds", 2.0), ("threads", 2.0)), 1):
            ref, lo, hi, ok = _flat([p[i] for p in pts], slack)
            ok_all &= ok
            drift = 100.0 * (pts[-1][i] - ref) / ref if ref else 0.0
            figures[f"{name}_{what}_at_warmup"] = ref
            figures[f"{name}_{what}_min"] = lo
            figures[f"{name}_{what}_max"] = hi
            figures[f"{name}_{what}_drift_pct"] = round(drift, 2)
            if what == "rss_mib":
                spread = 100.0 * max(hi - ref, ref - lo) / ref
                figures[f"{name}_rss_spread_pct"] = round(spread, 2)
                rows.append((f"{name}_rss_spread_pct", spread, f"<= {LIMIT_PCT:g}", "ok" if ok else "MISS"))
                rows.append((f"{name}_rss_mib_at_warmup", ref, "", ""))
            else:
                rows.append((f"{name}_{what}_range", hi - lo, "flat", "ok" if ok else "MISS"))
    figures.update(
        day_simulated_h=round(day_s / 3600.0, 3),
        reached_simulated_h=round(reached_h, 3),
        wall_s=round(wall_s, 1),
        samples=sum(len(s) for s in series.values()),
        passes_in_db=passes,
        messages_recorded=int(msgs[-1]) if msgs else 0,
        restarts=sum(restarts.values()),
        valve_fallbacks=fallbacks,
        flat_within_10_pct=ok_all,
    )
    if a.json:
        print(json.dumps(figures))
        return
    print(f"a day at accelerated simulated time: {figures['reached_simulated_h']:.2f} of {day_s / 3600:.2f} simulated "
          f"hours in {wall_s:.0f} s, {passes} passes, {figures['messages_recorded']} messages, "
          f"{figures['restarts']} restarts, {fallbacks} valve fallbacks")  # fmt: skip
    print(f"after the warm-up ({warm_h:g} h): resident memory, open files and threads of every node")
    print(f"  {'node':<11} {'RSS MiB at warm-up':>18} {'max':>7} {'drift %':>8} {'spread %':>9} "
          f"{'fds':>9} {'threads':>9}")  # fmt: skip
    for name in ("record", "recorder", "controller", "valve", "sensors"):
        if f"{name}_rss_mib_at_warmup" not in figures:
            continue
        f = figures
        print(f"  {name:<11} {f[f'{name}_rss_mib_at_warmup']:>18.1f} {f[f'{name}_rss_mib_max']:>7.1f} "
              f"{f[f'{name}_rss_mib_drift_pct']:>8.2f} {f[f'{name}_rss_spread_pct']:>9.2f} "
              f"{f[f'{name}_fds_min']:>4.0f}-{f[f'{name}_fds_max']:<4.0f} "
              f"{f[f'{name}_threads_min']:>4.0f}-{f[f'{name}_threads_max']:<4.0f}")  # fmt: skip
    print(f"  target: each within {LIMIT_PCT:g} % of its value at the warm-up's end: "
          + ("ok" if ok_all else "MISS"))


if __name__ == "__main__":
    main()
