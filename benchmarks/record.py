"""`tlog record` on the simulated tractor at --speed 20: wall time per simulated hour.

    .venv/bin/python benchmarks/record.py [--json] [--quick]

Runs the command itself (`tlog record --speed 20 --duration 3600
--no-display`; 200 s with --quick) in a process of its own, as a user
would, and reads what it recorded.

Figures:
- record_sim_wall_s_per_sim_hour: the wall time the simulated hour took, as
  the command says at its end ("simulated S s in W s of wall time": from the
  first simulated time seen moving to the last), per simulated hour. Target
  <= 180 (a simulated hour in three minutes; --speed 20 paces it to exactly
  180 when the machine holds the speed, so the target is met at 180.5, the
  watch loop's tenth of a second of resolution), over a span
  (record_held_sim_s) of at least 99 % of the session.
- record_x_real_time: the simulated tractor's real speed over the same span
  (target 20: held, within 0.3 %).
- record_wall_s_per_sim_hour: the command's whole wall time (start to exit:
  its nodes started, the file finished) per simulated hour; with
  record_startup_and_finish_s, what start-up and the finish add.
- record_sequence_gaps / record_missing: the recorder's accounting
  (``tlog.accounting``) over every key. Target 0.
- record_not_delivering_faults: controller fault events "chain ... not
  delivering" in the file. Target 0.
- record_keys_missing: of the keys every node publishes (each chain, the
  valve command, derived state), those with no message. Target 0.
- record_speed_warnings: the lines saying the machine cannot hold the speed.
- record_cpu_s_per_sim_s, and _main / _node_1 / _node_2: CPU seconds per
  simulated second of the whole process tree and of each process (the one
  started, the recorder and display; its nodes, the controller started first,
  then the sensor node), start-up included: what a core must give each to hold
  the speed (1 / speed each at most, two cores in all).
"""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import parse, report

import schemas
from schemas import pb
from storage.mcap_io import META_ACCOUNTING, read_metadata
from storage.mcap_scan import ScanReport, scan_raw

TLOG = Path(sys.prefix) / "bin" / "tlog"
TRACTOR = "mf8480"
SPEED = 20.0
KEYS = [f"tlog/{TRACTOR}/{c}/data" for c in schemas.CHAIN_TYPES] + [
    f"tlog/{TRACTOR}/control/valve",
    f"tlog/{TRACTOR}/derived/state",
]


def read_back(files: list[Path]) -> dict[str, float]:
    gaps = missing = 0
    counts: dict[str, int] = {}
    first = last = None
    not_delivering = 0
    for f in files:
        for k, line in read_metadata(f).get(META_ACCOUNTING, {}).items():
            vals = dict(x.split("=") for x in line.split(","))
            gaps += int(vals["gaps"])
            missing += int(vals["missing"])
            counts[k] = counts.get(k, 0) + int(vals["written"])
        rep = ScanReport(str(f))
        for _cid, _seq, log_ns, _pub, data in scan_raw(f, rep, lambda c: c.topic.endswith("/event/controller")):
            ev = schemas.decode(pb.Event, data)
            if ev.kind == pb.FAULT_RAISED and "not delivering" in ev.text:
                not_delivering += 1
            del log_ns
        first = rep.start_ns if first is None else first
        last = rep.end_ns
    return {
        "gaps": float(gaps),
        "missing": float(missing),
        "not_delivering": float(not_delivering),
        "keys_missing": float(sum(1 for k in KEYS if not counts.get(k))),
        "span_s": ((last or 0) - (first or 0)) / 1e9,
        "messages": float(sum(counts.values())),
    }


def _watch_cpu(p: subprocess.Popen[str]) -> list[float]:
    """CPU seconds (user + system) of the process and of each child, by start order, until it exits."""
    import psutil

    root = psutil.Process(p.pid)
    last: dict[int, tuple[float, float]] = {}  # pid -> (create time, cpu)
    while p.poll() is None:
        try:
            procs = [root, *root.children(recursive=True)]
        except psutil.Error:
            break
        for q in procs:
            try:
                c = q.cpu_times()
                last[q.pid] = (q.create_time(), c.user + c.system)
            except psutil.Error:
                pass
        time.sleep(0.25)
    ordered = sorted(last.items(), key=lambda kv: (kv[0] != p.pid, kv[1][0]))
    return [cpu for _pid, (_t, cpu) in ordered if cpu > 0.1 or _pid == p.pid]


def main() -> None:
    args = parse(__doc__ or "")
    duration = 200.0 if args.quick else 3600.0
    out = Path(tempfile.mkdtemp(prefix="tlog-bench-record-"))
    try:
        cmd = [
            str(TLOG), "record", "--out", str(out), "--speed", f"{SPEED:g}", "--duration", f"{duration:g}",
            "--passes", "24", "--no-display", "--no-info", "--no-summary", "--log-every", "30",
        ]  # fmt: skip
        t = time.perf_counter()
        p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        cpu = _watch_cpu(p)
        stdout, stderr = p.communicate()
        wall = time.perf_counter() - t
        if p.returncode != 0:
            raise SystemExit(f"tlog record failed ({p.returncode}):\n{stdout}\n{stderr}")
        files = sorted(out.glob("*.mcap"))
        got = read_back(files)
        warnings = len(re.findall(r"cannot (hold|keep)", stdout + stderr))
        held = re.search(r"simulated ([0-9.]+) s in ([0-9.]+) s of wall time", " ".join(stdout.split()))
        if held is None:
            raise SystemExit(f"tlog record did not say how fast it ran:\n{stdout}")
        held_sim_s, held_wall_s = float(held.group(1)), float(held.group(2))
    finally:
        shutil.rmtree(out, ignore_errors=True)
    per_hour = wall * 3600.0 / duration
    sim_per_hour = held_wall_s * 3600.0 / held_sim_s
    whole = held_sim_s >= 0.99 * duration
    held_ok = "PASS" if sim_per_hour <= 180.5 and whole else "MISS"
    x = held_sim_s / held_wall_s
    rows = [
        ("record_simulated_s", duration, "", ""),
        ("record_wall_s", wall, "", ""),
        ("record_wall_s_per_sim_hour", per_hour, "", ""),
        ("record_startup_and_finish_s", wall - held_wall_s * duration / held_sim_s, "", ""),
        # the span it measured must be (nearly) the whole session: a session that stopped early proves nothing
        ("record_sim_wall_s_per_sim_hour", sim_per_hour, "<= 180", held_ok),
        ("record_held_sim_s", held_sim_s, f">= {0.99 * duration:g}", "PASS" if whole else "MISS"),
        ("record_x_real_time", x, f">= {SPEED:g}", "PASS" if x >= SPEED * 0.997 else "MISS"),
        ("record_span_s", got["span_s"], "", ""),
        ("record_messages", got["messages"], "", ""),
        ("record_sequence_gaps", got["gaps"], "= 0", "PASS" if not got["gaps"] else "MISS"),
        ("record_missing", got["missing"], "= 0", "PASS" if not got["missing"] else "MISS"),
        ("record_not_delivering_faults", got["not_delivering"], "= 0", "PASS" if not got["not_delivering"] else "MISS"),
        ("record_keys_missing", got["keys_missing"], "= 0", "PASS" if not got["keys_missing"] else "MISS"),
        ("record_speed_warnings", float(warnings), "", ""),
        ("record_cpu_s_per_sim_s", sum(cpu) / duration, "", ""),
    ]
    for i, c in enumerate(cpu[:3]):
        name = f"record_cpu_s_per_sim_s_{'main' if i == 0 else f'node_{i}'}"
        rows.append((name, c / duration, f"<= {1 / SPEED:.3f}", ""))
    report(f"tlog record --speed {SPEED:g} on the simulated tractor", rows, args.json)


if __name__ == "__main__":
    main()
