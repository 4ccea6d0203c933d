"""`tlog record --tractor-bus isobus` end to end: the simulated tractor's own
ECU on a bus across processes (tlog_udp), its messages recorded on their own
keys, tlog's controller driving the hitch through 65090 (the tractor's own
position control otherwise), the file verified, and the pass's two draughts
side by side in `tlog passes show`."""

from __future__ import annotations

import json
from pathlib import Path

from typer.testing import CliRunner

import schemas
from logger.cli import app
from schemas import pb
from storage.mcap_io import read_messages

runner = CliRunner()


def test_the_whole_loop_on_the_tractor_bus(tmp_path: Path) -> None:
    out = tmp_path / "rec"
    r = runner.invoke(
        app,
        ["record", "--out", str(out), "--tractor-bus", "isobus", "--duration", "70", "--speed", "5",
         "--passes", "1", "--length", "80", "--no-display", "--log-every", "30", "--no-fsync"],
    )  # fmt: skip
    assert r.exit_code == 0, r.output
    files = sorted(out.glob("*.mcap"))
    assert len(files) == 1
    counts: dict[str, int] = {}
    events: list[pb.Event] = []
    commands: list[int] = []
    codes: list[tuple[int, float]] = []
    t_cmd: list[int] = []
    for m in read_messages(files[0]):
        key = m.topic.split("/", 2)[2]
        counts[key] = counts.get(key, 0) + 1
        if key == "event/valve":
            events.append(schemas.decode(pb.Event, m.data))
        elif key == "can/HPTOC":
            j = schemas.decode(pb.J1939Message, m.data)
            commands.append(int(next(s.raw for s in j.signals if s.name == "RearHitchPositionCommand")))
            t_cmd.append(j.t_ns)
            assert next(s.raw for s in j.signals if s.name == "FrontHitchPositionCommand") == 0xFF
        elif key == "can/RHS":
            j = schemas.decode(pb.J1939Message, m.data)
            codes.append((j.t_ns, next(s.value for s in j.signals if s.name == "RearHitchExitReasonCode")))
    # every 100 ms of simulated time, each on its own key
    for k in ("can/RHS", "can/WBSD", "can/GBSD"):
        assert counts[k] >= 690, (k, counts[k])
    assert counts["can/TFR"] >= 1
    # tlog commanded the hitch (in work, about 50 s at 10 Hz) and was never handed back
    kinds = [pb.EventKind.Name(e.kind) for e in events]
    assert "VALVE_ENGAGED" in kinds and "VALVE_FALLBACK" not in kinds, [e.text for e in events]
    assert len(commands) > 300 and len(set(commands)) > 3  # the controller moved it
    # all clear while tlog streams; once it lets go at the headland the tractor's timeout (5) may follow
    assert {c for t, c in codes if t_cmd[0] < t < t_cmd[-1]} == {0.0}
    v = runner.invoke(app, ["verify", str(files[0])])
    assert v.exit_code == 0, v.output
    s = runner.invoke(app, ["passes", "show", "1", "--db", str(out / "tlog.sqlite"), "--format", "json"])
    assert s.exit_code == 0, s.output
    row = json.loads(s.output)[0]
    assert abs(row["depth_mm_mean"] - 400.0) < 30.0  # through the tractor's hitch command
    assert row["draft_samples"] > 300
    assert abs(row["draft_diff_kn"]) < 0.05 * row["draft_tlog_kn"] and row["draft_r"] > 0.8
    t = runner.invoke(app, ["passes", "show", "1", "--db", str(out / "tlog.sqlite")])
    assert "tractor's own draft" in t.output and "correlation r" in t.output


def test_an_unknown_tractor_bus_is_refused(tmp_path: Path) -> None:
    r = runner.invoke(app, ["record", "--out", str(tmp_path), "--tractor-bus", "canopen", "--duration", "1"])
    assert r.exit_code != 0 and "isobus" in r.output
