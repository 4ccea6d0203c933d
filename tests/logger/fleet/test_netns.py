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

#: a long file: the test command starts it first (tests/conftest.py)
pytestmark = pytest.mark.slow

HERE = Path(__file__).parent
TRACTORS = ["t1", "t2", "t3"]
CUT = "t2"
SPEED = 3.0  # simulated time per wall-clock time (less where the CPU cannot keep up: the sims slow down)
#: per tractor (simulated s, pass length m): the cut one a 100 m pass long enough to be cut in its
#: middle, the others a short pass each (the machine's 2 cores run all three simulators)
RUNS = {"t1": (36.0, 40.0), "t2": (66.0, 100.0), "t3": (36.0, 40.0)}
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
            listen = f"tcp/0.0.0.0:{port}" if fleet.namespaces else f"tcp/127.0.0.1:{port}"
            tlog = [sys.executable, "-m", "logger.cli"]
            try:
                r_ready, o_ready = tmp_path / "router.ready", tmp_path / "office.ready"
                router = subprocess.Popen(
                    [*office_prefix, *tlog, "node", "router", "--listen", listen, "--users", str(users),
                     "--ready-file", str(r_ready)],
                    stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                )
                procs.append(router)
                _wait_for(lambda: r_ready.exists() or router.poll() is not None, 60, "the office router")
                office = subprocess.Popen(
                    [*office_prefix, *tlog, "node", "office", "--connect", f"tcp/127.0.0.1:{port}",
                     "--password-file", str(pwf["office"]), "--db", sock_url, "--out", str(out),
                     "--ready-file", str(o_ready)],
                    stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                )
                procs.append(office)
                _wait_for(lambda: o_ready.exists() or office.poll() is not None, 60, "the office node")
                assert office.poll() is None, office.communicate()[1][-3000:]
                tractors = {}
                for n, t in enumerate(TRACTORS, 1):
                    p = subprocess.Popen(
                        [*fleet.run_in(fleet.links[t].ns), *tlog, "record", "--out", str(tmp_path / t),
                         "--tractor", t, "--connect", fleet.links[t].endpoint, "--user", t,
                         "--password-file", str(pwf[t]), "--seed", str(n), "--passes", "1", "--length",
                         str(RUNS[t][1]), "--duration", str(RUNS[t][0]), "--speed", str(SPEED), "--split-duration",
                         f"{SPLIT_SIM_S:g}s", "--sync-every", "5", "--field", "fleet-field", "--no-display",
                         "--no-fsync", "--no-info", "--min-free", "0"],
                        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                    )
                    procs.append(p)
                    tractors[t] = p
                # the cut, in the middle of the tractor's pass
                t_launch = time.monotonic()
                _wait_for(lambda: any((out / CUT / "live").glob("*.mcap")), 60, f"{CUT}'s live stream at the office")
                t_live = time.monotonic()
                time.sleep(CUT_AFTER_S)
                fleet.cut(CUT)
                time.sleep(CUT_FOR_S)
                fleet.restore(CUT)
                results = {}
                t_done: dict[str, float] = {}
                for t, p in tractors.items():
                    o, e = p.communicate(timeout=240)
                    t_done[t] = time.monotonic() - t_launch
                    assert p.returncode == 0, (o[-2000:], e[-3000:])
                    assert "sync to the office complete" in o, o[-2000:]
                    results[t] = sorted((tmp_path / t).glob("*.mcap"))
                time.sleep(1.0)
                office.send_signal(signal.SIGTERM)
                o, e = office.communicate(timeout=60)
                assert office.returncode == 0, e[-3000:]
                office_stats = {"out": o.strip().splitlines()[-1], "err": e}
                router.send_signal(signal.SIGTERM)
                router.communicate(timeout=30)
                print(f"timing: live after {t_live - t_launch:.1f} s, tractors done {t_done}, "
                      f"office stopped {time.monotonic() - t_launch:.1f} s")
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


def _check(engine: Any, tmp: Path, out: Path, results: dict[str, list[Path]], office_stats: dict[str, Any]) -> None:
    assert "last error" not in office_stats["err"], office_stats["err"][-3000:]
    assert "0 bad sync request(s)" in office_stats["out"], office_stats["out"]
    for t, files in results.items():
        assert len(files) >= (3 if t == CUT else 2), (t, files)
        # its own recorder kept writing through the cut: no message missing on the tractor
        for f in files:
            acc = _accounting(f)
            assert acc and all(v.get("missing", 0) == 0 for v in acc.values()), (t, f.name, acc)
    with engine.connect() as c:
        rows = c.execute(text("SELECT tractor, session_id, number, count(*) FROM pass "
                              "GROUP BY tractor, session_id, number")).all()
    at_office = {(t, s, n): k for t, s, n, k in rows}
    for t in TRACTORS:
        local = sdb.list_passes(sdb.open_db(tmp / t / "tlog.sqlite"))
        want = {(t, p["session_id"], p["number"]) for p in local}
        got = {k for k in at_office if k[0] == t}
        assert want and got == want and all(at_office[k] == 1 for k in want), (t, want, got)
    ledger = fleet_db.files_of(engine)
    live_whole = {(f["tractor"], f["name"]): f["sha256"] for f in ledger if f["copy"] == "live" and f["sha256"]}
    synced = {(f["tractor"], f["name"]) for f in ledger if f["copy"] == "synced" and f["state"] == "complete"}
    for t in TRACTORS:
        for f in results[t]:
            copy = out / t / "synced" / f.name
            if (t, f.name) in synced:
                assert _sha(copy) == _sha(f), f"{copy} is not a byte-identical copy of {f}"
                assert "synced from tractor" in _info(copy)
            else:
                assert live_whole.get((t, f.name)) == _sha(f), f"{t}: {f.name} neither synced nor whole live"
    cut_synced = [n for (t, n) in synced if t == CUT]
    assert cut_synced, "the file the cut went through was not sent"
    # the live files of the cut tractor show the gap in their accounting, and say what they are
    live = sorted((out / CUT / "live").glob("*.mcap"))
    assert live and all(read_metadata(p)[META_RECORDING]["copy"] == "live" for p in live)
    assert "fleet copy: live" in _info(live[0])
    missing = sum(v.get("missing", 0) for p in live for k, v in _accounting(p).items() if k.endswith("/data"))
    gaps = sum(v.get("gaps", 0) for p in live for k, v in _accounting(p).items() if k.endswith("/pots/data"))
    assert gaps >= 1 and missing > 100, (gaps, missing)
    states = {r["tractor"]: r for r in fleet_db.tractors(engine)}
    assert set(states) == set(TRACTORS)
    assert states[CUT]["link_downs"] >= 1 and states[CUT]["live_missing"] > 0
    assert all(states[t]["pending_files"] == 0 and states[t]["pending_passes"] == 0 for t in TRACTORS)
    status = _status(engine.url.render_as_string(hide_password=False))
    assert [s["tractor"] for s in status] == TRACTORS and all(s["pending_files"] == 0 for s in status)
    print(json.dumps({"office": office_stats["out"], "cut_synced": sorted(cut_synced), "live_missing": missing}))


def _info(path: Path) -> str:
    from typer.testing import CliRunner

    from logger.cli import app

    r = CliRunner().invoke(app, ["info", str(path)])
    assert r.exit_code == 0, r.output
    return str(r.output)


def _status(url: str) -> list[dict[str, Any]]:
    from typer.testing import CliRunner

    from logger.cli import app

    r = CliRunner().invoke(app, ["fleet", "status", "--db", url, "--format", "json"])
    assert r.exit_code == 0, r.output
    return list(json.loads(r.output))
