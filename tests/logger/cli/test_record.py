"""`tlog record`, `tlog info` and `tlog recover` through the command line."""

from __future__ import annotations

import contextlib
import json
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

from typer.testing import CliRunner

from logger.cli import app
from storage.mcap_scan import describe

runner = CliRunner()


def test_record_duration_writes_a_finished_file_and_prints_info(tmp_path: Path) -> None:
    out = tmp_path / "rec"
    r = runner.invoke(
        app,
        [
            "record",
            "--out",
            str(out),
            "--duration",
            "6",
            "--speed",
            "4",
            "--passes",
            "1",
            "--length",
            "60",
            "--no-display",
            "--log-every",
            "0.5",
            "--no-fsync",
            "--field",
            "North 7",
            "--operator",
            "Ann",
        ],
    )
    assert r.exit_code == 0, r.output
    files = sorted(out.glob("*.mcap"))
    assert len(files) == 1
    i = describe(files[0])
    assert i.finalised
    # log times are receipt times on the recording clock: a loaded machine stamps the first blocks late;
    # that the recording is whole is the pots count below (600 blocks of 10 ms, no gaps)
    assert abs(i.duration_s - 6.0) < 0.5
    meta = i.metadata["tlog.recording"]
    assert meta["field"] == "North 7" and meta["operator"] == "Ann" and meta["source"] == "sim"
    assert meta["config_identity"] and meta["tlog_version"]
    assert {a[0] for a in i.attachments} == {"tlog-config.toml", "tlog-config.json"}
    topics = {c.topic: c for c in i.channels}
    assert topics["tlog/mf8480/pots/data"].messages == 600 and topics["tlog/mf8480/pots/data"].gaps == 0
    assert "recorded" in r.output and "finalised" in r.output and "t=" in r.output  # summary, info, log lines


def test_sigterm_finishes_the_file(tmp_path: Path) -> None:
    out = tmp_path / "rec"
    exe = Path(sys.prefix) / "bin" / "tlog"
    p = subprocess.Popen(
        [str(exe), "record", "--out", str(out), "--speed", "2", "--no-display", "--no-fsync"],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and p.poll() is None:
        files = list(out.glob("*.mcap"))
        if files and files[0].stat().st_size > 200_000:
            break
        time.sleep(0.1)
    p.send_signal(signal.SIGTERM)
    text, _ = p.communicate(timeout=60)
    assert p.returncode == 0, text
    f = sorted(out.glob("*.mcap"))[0]
    i = describe(f)
    assert i.finalised and i.messages > 1000, text
    assert "total" in text and "finalised" in text


def test_info_and_recover_commands(tmp_path: Path, record_sim) -> None:  # type: ignore[no-untyped-def]
    f = record_sim(tmp_path / "rec", 3)
    r = runner.invoke(app, ["info", str(f), "--format", "json"])
    assert r.exit_code == 0, r.output
    d = json.loads(r.output)[0]
    assert d["finalised"] and d["messages"] > 1000 and abs(d["duration_s"] - 3.0) < 0.5  # receipt times
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(f.read_bytes()[: f.stat().st_size * 2 // 3])
    r = runner.invoke(app, ["info", str(cut)])
    assert r.exit_code == 0 and "NOT finalised" in r.output
    r = runner.invoke(app, ["recover", str(cut)])
    assert r.exit_code == 0, r.output
    fixed = tmp_path / "cut.recovered.mcap"
    assert "kept" in r.output and "lost" in r.output and fixed.exists()
    assert describe(fixed).finalised
    junk = tmp_path / "junk.mcap"
    junk.write_text("hello")
    r = runner.invoke(app, ["info", str(junk)])
    assert r.exit_code == 1 and "not an MCAP file" in r.output
    r = runner.invoke(app, ["recover", str(junk)])
    assert r.exit_code == 1 and "not an MCAP file" in r.output


def test_bad_sizes_and_unknown_sources_are_clear_errors(tmp_path: Path) -> None:
    r = runner.invoke(app, ["record", "--out", str(tmp_path), "--split-size", "lots"])
    assert r.exit_code == 2 and "a size such as" in r.output
    r = runner.invoke(app, ["record", "--out", str(tmp_path), "--source", "nosuch"])
    assert r.exit_code == 2 and "no source named 'nosuch'" in r.output


def test_min_free_above_the_free_space_refuses_with_a_clear_message(tmp_path: Path) -> None:
    import shutil

    free = shutil.disk_usage(tmp_path).free
    r = runner.invoke(
        app,
        ["record", "--out", str(tmp_path / "r"), "--duration", "2", "--no-display", "--min-free", str(free + 10**12)],
    )
    assert r.exit_code == 1
    assert "below --min-free" in r.output


def test_a_live_recording_is_the_offline_simulated_one_message_for_message(tmp_path: Path, preset) -> None:  # type: ignore[no-untyped-def]
    """`tlog record` on the simulated tractor (its nodes on the bus, paced by
    the wall clock) and ``logger.offline.simfile`` (no bus, as fast as it
    goes) record the same field and seed alike: every sensor message, valve
    command, derived state and event, byte for byte, the loop closed through
    the valve and the implement lowered into work."""
    from fieldsim import FieldSpec, HitchSpec, SimSpec
    from logger.cli.common import default_dial
    from logger.offline.simfile import write_simulated_recording
    from logger.runtime.record import RecordOptions
    from storage.mcap_io import WriterOptions
    from storage.mcap_scan import ScanReport, scan

    r = CliRunner().invoke(
        app,
        [
            "record", "--out", str(tmp_path / "live"), "--duration", "14", "--speed", "8", "--passes", "1",
            "--length", "60", "--no-display", "--no-fsync", "--no-info", "--min-free", "0", "--no-summary",
        ],
    )  # fmt: skip
    assert r.exit_code == 0, r.output
    dial = default_dial(preset, "tlog", preset.control.set_depth_mm)
    spec = SimSpec(seed=1, field=FieldSpec(passes=1, length_m=60), hitch=HitchSpec(mode="tlog", dial=dial))
    off = write_simulated_recording(
        preset, spec, 14.0, RecordOptions(tmp_path / "off", writer=WriterOptions(fsync=False), min_free_bytes=0)
    )

    def by_key(f: Path) -> dict[str, list[bytes]]:
        rep, out = ScanReport(str(f)), {}  # type: ignore[var-annotated]
        for m in scan(f, rep):
            out.setdefault(rep.channels[m.channel_id].topic, []).append(m.data)
        return out

    live, offline = by_key(sorted((tmp_path / "live").glob("*.mcap"))[0]), by_key(off.files[0])
    assert live.keys() == offline.keys()
    for k in live:
        assert live[k] == offline[k], k
    assert len(live["tlog/mf8480/pots/data"]) == 1400
    from schemas import decode, pb

    events = [decode(pb.Event, d) for d in live["tlog/mf8480/event/controller"]]
    # the lead-in is the first headland: the rolling radius calibrated there, alike live and offline
    radius = [e for e in events if e.channel == "rolling_radius"]
    assert radius and radius[0].kind == pb.SETTINGS_CHANGED and "basis=calibrated" in radius[0].text
    events = [e for e in events if e.channel != "rolling_radius"]
    kinds = [e.kind for e in events]
    assert kinds[0] == pb.PASS_STARTED and pb.PASS_ENDED not in kinds  # in work: tlog's valve commands drove the hitch
    # issue 13's simulator: entering work the depth wheel lags the prediction for a moment (AID_PLAUSIBILITY
    # raised and cleared within a second; the physics branch's controller raises it at the same sample)
    assert {e.channel for e in events if e.kind == pb.FAULT_RAISED} <= {"AID_PLAUSIBILITY"}


def test_asked_for_more_than_the_machine_can_do_it_says_so_once_and_shows_the_real_speed(tmp_path: Path) -> None:
    r = runner.invoke(
        app,
        [
            "record", "--out", str(tmp_path), "--duration", "90", "--speed", "1000000", "--no-display",
            "--no-fsync", "--no-info", "--min-free", "0", "--no-summary", "--log-every", "0.5",
            "--passes", "1", "--length", "200",
        ],
    )  # fmt: skip
    # 90 simulated seconds: several seconds of wall time even at 30x (the warning waits for a factor over 2 s)
    assert r.exit_code == 0, r.output
    text = " ".join(r.output.split())  # the console wraps long lines
    said = re.findall(r"cannot hold --speed 1000000: running as fast as it can \(about ([0-9.]+)x\)", text)
    assert len(said) == 1 and 0.0 < float(said[0]) < 100_000, r.output
    speeds = [float(m) for m in re.findall(r"speed ([0-9.]+)x of 1000000x", text)]
    assert speeds and all(0.0 < x < 100_000 for x in speeds), r.output  # the real factor, not the one asked
    # and at the end, the whole session's: simulated time over the wall time it took, start-up left out
    held = re.findall(r"simulated ([0-9.]+) s in ([0-9.]+) s of wall time: ([0-9.]+)x of 1000000x", text)
    assert len(held) == 1, r.output
    sim_s, wall_s, x = map(float, held[0])
    assert 80.0 < sim_s <= 90.0 and x < 100_000
    assert abs(sim_s / wall_s - x) <= 0.005 + x * (0.005 / sim_s + 0.005 / wall_s)  # each printed to 2 decimals


def test_a_node_that_dies_stops_the_recording_with_its_error_and_the_file_finished(tmp_path: Path) -> None:
    import psutil

    out = tmp_path / "rec"
    exe = Path(sys.prefix) / "bin" / "tlog"
    p = subprocess.Popen(
        [str(exe), "record", "--out", str(out), "--speed", "2", "--no-display", "--no-fsync", "--no-summary"],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    deadline = time.monotonic() + 90
    while time.monotonic() < deadline and p.poll() is None:
        files = list(out.glob("*.mcap"))
        if files and files[0].stat().st_size > 100_000:
            break
        time.sleep(0.1)
    nodes = [c for c in psutil.Process(p.pid).children() if "spawn_main" in " ".join(c.cmdline())]
    assert len(nodes) == 2
    nodes[0].kill()
    text, _ = p.communicate(timeout=60)
    assert p.returncode == 1, text
    assert re.search(r"the (controller|sensor node) stopped", text), text
    assert describe(sorted(out.glob("*.mcap"))[0]).finalised


def test_a_second_simulated_run_into_the_same_folder_keeps_the_first(tmp_path: Path) -> None:
    """The simulated tractor starts at the same simulated time each run, so its file name is the same:
    the second run's files carry ``_run02`` (sorting after the first's), and the first is untouched."""
    out = tmp_path / "rec"
    args = ["record", "--out", str(out), "--duration", "3", "--speed", "6", "--passes", "1", "--length", "60",
            "--no-display", "--no-fsync", "--no-info"]  # fmt: skip
    r = runner.invoke(app, [*args, "--seed", "1"])
    assert r.exit_code == 0, r.output
    (first,) = sorted(out.glob("*.mcap"))
    before = first.read_bytes()
    r = runner.invoke(app, [*args, "--seed", "2"])
    assert r.exit_code == 0, r.output
    files = sorted(out.glob("*.mcap"))
    assert len(files) == 2 and files[0] == first and first.read_bytes() == before
    assert files[1].name == first.name.replace("_0000.mcap", "_run02_0000.mcap")
    seeds = [describe(f).metadata["tlog.recording"]["sim_seed"] for f in files]
    assert seeds == ["1", "2"]
    import sqlite3

    with contextlib.closing(sqlite3.connect(out / "tlog.sqlite")) as db:
        rows = db.execute("SELECT name, session_id FROM recording ORDER BY id").fetchall()
    assert [r[0] for r in rows] == [f.name for f in files] and rows[0][1] != rows[1][1]  # two sessions, kept apart
