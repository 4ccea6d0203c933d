"""Three tractor hosts and an office host (router, office node, PostgreSQL),
each a network namespace of its own joined by veth pairs; one tractor's link
is pulled for a while in the middle of its pass and put back.

Where namespaces cannot be made (not root), the same test runs on loopback
ports, each tractor through a TCP relay that is cut instead, and says so.

Durations are parameters: the shortest that proves the point (a cut longer
than Zenoh's 10 s lease, so the session really drops and reconnects)."""

from __future__ import annotations

import hashlib
import json
import os
import signal
import subprocess
import sys
import time
import warnings
from pathlib import Path
from typing import Any

import pytest
from sqlalchemy import text

from storage import fleet_db
from storage import summary_db as sdb
from storage.mcap_io import META_ACCOUNTING, META_RECORDING, read_metadata
from tests.logger.fleet.conftest import PASSWORDS, free_port
from tests.logger.fleet.hosts import fleet_hosts, namespaces_possible, postgres_on

HERE = Path(__file__).parent
TRACTORS = ["t1", "t2", "t3"]
CUT = "t2"
SPEED = 3.0  # simulated time per wall-clock time
DURATION_SIM_S = 66.0  # one 100 m pass and its run-in
SPLIT_SIM_S = 20.0  # the tractors' files: the cut spans one whole file and parts of two
CUT_AFTER_S = 4.0  # wall seconds after the office first hears the tractor: mid-pass
CUT_FOR_S = 12.0  # wall seconds (36 s simulated); longer than the 10 s lease


def _sha(p: Path) -> str:
    return hashlib.sha256(p.read_bytes()).hexdigest()


def _wait_for(cond: Any, timeout_s: float, what: str) -> None:
    end = time.monotonic() + timeout_s
    while not cond():
        if time.monotonic() > end:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.1)


def _accounting(path: Path) -> dict[str, dict[str, int]]:
    acc = read_metadata(path).get(META_ACCOUNTING, {})
    return {k: {kv.split("=")[0]: int(kv.split("=")[1]) for kv in v.split(",")} for k, v in acc.items()}


def test_three_tractors_one_cut_every_pass_and_recording_at_the_office(tmp_path: Path) -> None:
    why = namespaces_possible()
    if why:
        warnings.warn(f"network namespaces cannot be made here ({why}): the fleet runs on loopback ports, "
                      "each tractor's link a TCP relay that is cut instead", stacklevel=1)
    users = tmp_path / "users.txt"
    users.write_text("".join(f"{u}:{pw}\n" for u, pw in PASSWORDS.items()))
    pwf = {}
    for u, pw in PASSWORDS.items():
        pwf[u] = tmp_path / f"{u}.password"
        pwf[u].write_text(pw + "\n")
    port = 7447 if not why else free_port()
    procs: list[subprocess.Popen[str]] = []
    with fleet_hosts(TRACTORS, port) as fleet:
        office_prefix = fleet.run_in(fleet.office_ns)
        with postgres_on(office_prefix, 5432 if fleet.namespaces else free_port()) as pg:
            if pg is None:
                pytest.skip("PostgreSQL is not installed (Debian: apt-get install postgresql, as .ci/run does)")
            sock_url = f"postgresql+psycopg://tlog@/office?host={pg.root}&port={pg.url.rsplit(':', 1)[1].split('/')[0]}"
            out = tmp_path / "office"
            ready = tmp_path / "office.ready"
            listen = f"tcp/0.0.0.0:{port}" if fleet.namespaces else f"tcp/127.0.0.1:{port}"
            try:
                office = subprocess.Popen(
                    [*office_prefix, sys.executable, str(HERE / "host_office.py"), "--listen", listen,
                     "--users", str(users), "--password-file", str(pwf["office"]), "--db", sock_url,
                     "--out", str(out), "--ready", str(ready)],
                    stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                )
                procs.append(office)
                _wait_for(lambda: ready.exists() or office.poll() is not None, 60, "the office host")
                assert office.poll() is None, office.communicate()[1][-3000:]
                tractors = {}
                for n, t in enumerate(TRACTORS, 1):
                    p = subprocess.Popen(
                        [*fleet.run_in(fleet.links[t].ns), sys.executable, str(HERE / "host_tractor.py"),
                         "--tractor", t, "--connect", fleet.links[t].endpoint, "--password-file", str(pwf[t]),
                         "--out", str(tmp_path / t), "--seed", str(n), "--duration", str(DURATION_SIM_S),
                         "--speed", str(SPEED), "--split", str(SPLIT_SIM_S)],
                        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                    )
                    procs.append(p)
                    tractors[t] = p
                # the cut, in the middle of the tractor's pass
                _wait_for(lambda: any((out / CUT / "live").glob("*.mcap")), 60, f"{CUT}'s live stream at the office")
                time.sleep(CUT_AFTER_S)
                fleet.cut(CUT)
                time.sleep(CUT_FOR_S)
                fleet.restore(CUT)
                results = {}
                for t, p in tractors.items():
                    o, e = p.communicate(timeout=240)
                    assert p.returncode == 0, e[-3000:]
                    results[t] = json.loads(o.strip().splitlines()[-1])
                time.sleep(1.0)
                office.send_signal(signal.SIGTERM)
                o, e = office.communicate(timeout=60)
                assert office.returncode == 0, e[-3000:]
                office_stats = json.loads(o.strip().splitlines()[-1])
                office_stats["log"] = [ln for ln in e.splitlines() if "tlog.fleet" in ln][-40:]
            finally:
                for p in procs:
                    if p.poll() is None:
                        p.kill()
                        p.communicate()
            engine = sdb.make_engine(sock_url)
            try:
                _check(engine, tmp_path, out, results, office_stats)
            finally:
                engine.dispose()
    assert not any(ns in subprocess.run(["ip", "netns", "list"], capture_output=True, text=True).stdout
                   for ns in fleet.made)


def _check(engine: Any, tmp: Path, out: Path, results: dict[str, Any], office_stats: dict[str, Any]) -> None:
    print("\n".join(office_stats.pop("log")))
    assert not office_stats["error"], office_stats
    for t, r in results.items():
        assert not r["error"] and not r["db_error"], r
        assert r["final"]["complete"], (t, r["final"]["errors"])
        # its own recorder kept writing through the cut: no message missing on the tractor
        assert r["gaps"] == 0 and r["missing"] == 0, (t, r["gaps"], r["missing"])
        assert r["passes"] >= 1
    with engine.connect() as c:
        rows = c.execute(text("SELECT tractor, session_id, number, count(*) FROM pass "
                              "GROUP BY tractor, session_id, number")).all()
    at_office = {(t, s, n): k for t, s, n, k in rows}
    for t in TRACTORS:
        local = sdb.list_passes(sdb.open_db(tmp / t / "tlog.sqlite"))
        want = {(t, p["session_id"], p["number"]) for p in local}
        got = {k for k in at_office if k[0] == t}
        assert got == want and all(at_office[k] == 1 for k in want), (t, want, got)
    ledger = fleet_db.files_of(engine)
    live_whole = {(f["tractor"], f["name"]): f["sha256"] for f in ledger if f["copy"] == "live" and f["sha256"]}
    synced = {(f["tractor"], f["name"]) for f in ledger if f["copy"] == "synced" and f["state"] == "complete"}
    for t in TRACTORS:
        for f in map(Path, results[t]["files"]):
            copy = out / t / "synced" / f.name
            if (t, f.name) in synced:
                assert _sha(copy) == _sha(f), f"{copy} is not a byte-identical copy of {f}"
                assert json.loads(copy.with_name(f.name + ".sync.json").read_text())["copy"] == "synced"
            else:
                assert live_whole.get((t, f.name)) == _sha(f), f"{t}: {f.name} neither synced nor whole live"
    cut_synced = [n for (t, n) in synced if t == CUT]
    assert cut_synced, "the file the cut went through was not sent"
    # the live files of the cut tractor show the gap in their accounting
    live = sorted((out / CUT / "live").glob("*.mcap"))
    assert live and all(read_metadata(p)[META_RECORDING]["copy"] == "live" for p in live)
    missing = sum(v.get("missing", 0) for p in live for k, v in _accounting(p).items() if k.endswith("/data"))
    gaps = sum(v.get("gaps", 0) for p in live for k, v in _accounting(p).items() if k.endswith("/pots/data"))
    assert gaps >= 1 and missing > 100, (gaps, missing)
    states = {r["tractor"]: r for r in fleet_db.tractors(engine)}
    assert set(states) == set(TRACTORS)
    assert states[CUT]["link_downs"] >= 1 and states[CUT]["live_missing"] > 0
    assert all(states[t]["pending_files"] == 0 and states[t]["pending_passes"] == 0 for t in TRACTORS)
    print(json.dumps({"office": office_stats, "cut_synced": sorted(cut_synced), "live_missing": missing,
                      "namespaces": bool(os.geteuid() == 0)}))
