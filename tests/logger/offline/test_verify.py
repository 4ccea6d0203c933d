"""`tlog verify`: a live recording verifies clean, a changed control law
fails it, what-if moves the way it should; files it cannot verify."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest
from typer.testing import CliRunner

from logger.cli import app
from logger.offline.verify import VerifyError, verify

runner = CliRunner()


@pytest.fixture(scope="module")
def recording(tmp_path_factory, record_sim) -> Path:  # type: ignore[no-untyped-def]
    """Twenty simulated seconds of `tlog record` in work-rate mode (its own live controller)."""
    return record_sim(tmp_path_factory.mktemp("rec"), 20, "--mode", "work-rate")  # type: ignore[no-any-return]


def test_own_recording_verifies_clean(recording: Path) -> None:
    r = runner.invoke(app, ["verify", str(recording)])
    assert r.exit_code == 0, r.output
    assert "verified: all" in r.stdout
    rep = verify(recording)
    assert rep.ok and len(rep.run.commands) == len(rep.run.recorded_commands) == 2000
    assert len(rep.run.derived) == len(rep.run.recorded_derived) == 1000


def test_a_changed_control_law_fails_verification(recording: Path, monkeypatch, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    import processing.controller.core as controller

    orig = controller.control_step

    def changed(law, state, inp):  # type: ignore[no-untyped-def]
        out, st = orig(law, state, inp)
        return dataclasses.replace(out, command_v=out.command_v + 0.01), st  # "a code change": 10 mV more

    monkeypatch.setattr(controller, "control_step", changed)
    r = runner.invoke(app, ["verify", str(recording)])
    assert r.exit_code == 1, r.output
    assert "DIVERGES" in r.stdout and "control/valve.command_v" in r.stdout
    monkeypatch.undo()
    # a changed configuration does the same
    text = runner.invoke(app, ["config", "show"]).stdout.replace(
        "correction_fraction = 0.7", "correction_fraction = 0.5"
    )
    cfg = tmp_path / "other.toml"
    cfg.write_text(text)
    assert "correction_fraction = 0.5" in text
    r = runner.invoke(app, ["verify", str(recording), "--config", str(cfg)])
    assert r.exit_code == 1 and "DIVERGES" in r.stdout


def _figures(out: str) -> dict[str, tuple[float, float]]:
    """The "name  recorded | predicted" rows of the what-if table."""
    rows = {}
    for line in out.splitlines():
        if line.startswith("    ") and "|" in line:
            left, right = line.split("|")
            *name, value = left.split()
            rows[" ".join(name)] = (float(value), float(right))
    return rows


def test_what_if_moves_the_right_way(recording: Path) -> None:
    tight = runner.invoke(app, ["verify", str(recording), "--set", "work_mode=depth"])
    assert tight.exit_code == 0, tight.output
    assert "PREDICTED" in tight.stdout
    study = runner.invoke(app, ["verify", str(recording), "--set", "law=study", "--set", "work_mode=depth"])
    assert study.exit_code == 0, study.output
    line = next(ln for ln in study.stdout.splitlines() if "corrections" in ln)
    rec, new = (int(x) for x in line.replace(",", "").split() if x.isdigit())
    # the tracking law (recorded) trims at every step it acts; the study law corrects only outside its band
    assert new < rec
    shallow = runner.invoke(app, ["verify", str(recording), "--set", "set_depth_mm=300"])
    assert shallow.exit_code == 0, shallow.output
    f = _figures(shallow.stdout)
    assert f["mean draught, kN"][1] < f["mean draught, kN"][0]  # shallower: less predicted draught
    assert f["drawbar energy, kWh"][1] < f["drawbar energy, kWh"][0]
    bad = runner.invoke(app, ["verify", str(recording), "--set", "work_mode=sideways"])
    assert bad.exit_code == 2 and "work_mode" in bad.output
    bad = runner.invoke(app, ["verify", str(recording), "--set", "nosuch=1"])
    assert bad.exit_code == 2 and "no such control setting" in bad.output


def test_files_it_cannot_verify(tmp_path: Path) -> None:
    junk = tmp_path / "junk.mcap"
    junk.write_text("nope")
    r = runner.invoke(app, ["verify", str(junk)])
    assert r.exit_code == 2 and "not an MCAP file" in r.output
    from mcap.writer import Writer

    other = tmp_path / "other.mcap"
    with open(other, "wb") as fh:
        w = Writer(fh)
        w.start()
        w.finish()
    with pytest.raises(VerifyError, match="not a tlog recording"):
        verify(other)


def test_view_of_one_pass(recording: Path, tmp_path: Path) -> None:
    """`tlog view --pass` keeps the pass's time range only (this recording's pass 1 starts 10 s in)."""
    import subprocess
    import sys

    whole = runner.invoke(app, ["view", str(recording), "--out", str(tmp_path / "all.rrd")])
    one = runner.invoke(app, ["view", str(recording), "--pass", "1", "--out", str(tmp_path / "p1.rrd")])
    assert whole.exit_code == 0 and one.exit_code == 0, one.output

    def samples(out: str) -> int:
        return int(out.split(" samples")[0].split()[-1])

    assert 0 < samples(one.stdout) < 0.7 * samples(whole.stdout)
    v = subprocess.run(
        [str(Path(sys.prefix) / "bin" / "rerun"), "rrd", "verify", str(tmp_path / "p1.rrd")],
        capture_output=True,
        text=True,
    )
    assert v.returncode == 0, v.stderr
    bad = runner.invoke(app, ["view", str(recording), "--pass", "7", "--out", str(tmp_path / "p7.rrd")])
    assert bad.exit_code == 2 and "no pass 7" in bad.output


def test_an_offline_simulated_recording_verifies_clean_and_is_in_receipt_order(preset, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    """``logger.offline.simfile`` makes what ``tlog record`` makes: the configured
    blocks, the controller's outputs from those blocks in that order, log times
    that never go back."""
    from fieldsim import FieldSpec, SimSpec
    from logger.offline.simfile import write_simulated_recording
    from logger.runtime.record import RecordOptions
    from storage.mcap_io import WriterOptions, read_messages
    from storage.mcap_scan import ScanReport, scan

    s = write_simulated_recording(
        preset,
        SimSpec(seed=3, field=FieldSpec(passes=1, length_m=40.0)),
        12.0,
        RecordOptions(tmp_path, writer=WriterOptions(fsync=False), min_free_bytes=0),
    )
    rep = verify(s.files[0])
    assert rep.ok, rep.first
    assert len(rep.run.commands) == len(rep.run.recorded_commands) == 1200
    # in file order (the order the recorder received them) the log times never go back
    times = [m.log_time_ns for m in scan(s.files[0], ScanReport(str(s.files[0])))]
    assert times == sorted(times)
    pots = [m for m in read_messages(s.files[0]) if m.topic.endswith("/pots/data")]
    assert len(pots) == 1200


def test_a_split_recording_verifies_clean_across_its_files(preset, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    """A session split every 5 s (an open pin and a lifted depth wheel across
    the splits) verifies as one session under today's law, the controller's
    state carried from file to file, given as a folder or as files in any
    order; a later file alone starts mid-way and does not."""
    from fieldsim import Fault, FieldSpec, SimSpec
    from logger.offline.simfile import write_simulated_recording
    from logger.runtime.record import RecordOptions
    from storage.mcap_io import WriterOptions
    from storage.recording import SplitPolicy

    faults = (Fault("pin_open", 3.7, 0.6), Fault("depth_wheel_lift", 7.5, 1.0))
    out = tmp_path / "split"
    s = write_simulated_recording(
        preset,
        SimSpec(seed=5, field=FieldSpec(passes=1, length_m=40.0), faults=faults),
        12.0,
        RecordOptions(
            out, writer=WriterOptions(fsync=False), min_free_bytes=0, split=SplitPolicy(duration_ns=5 * 10**9)
        ),
    )
    files = sorted(Path(f) for f in s.files)
    assert len(files) == 3
    rep = verify(files)
    assert rep.ok, rep.first
    assert rep.run.files == 3 and len(rep.run.commands) == len(rep.run.recorded_commands) == 1200
    for args in ([str(out)], [str(f) for f in reversed(files)]):
        r = runner.invoke(app, ["verify", *args])
        assert r.exit_code == 0, r.output
        assert "+ 2 file(s) of its session" in r.stdout and f"verified: all {rep.compared} agree" in r.stdout
    alone = runner.invoke(app, ["verify", str(files[1])])
    assert alone.exit_code == 1 and "file 1 of its session" in alone.output


PRE = Path(__file__).resolve().parents[2] / "data" / "pre-issue-16"
#: what issue 13 (the simulator's own physics) changed in the derived state a recording made before it carries
MODELS_13 = {"dzf_kn", "dzr_kn", "slip_front", "slip_rear"}  # free-body weight transfer, rolling radius
ADDED_13 = {"engine_kw", "advice"}  # PDE from EEC1 (absent before: read as 0.0); the new advice
ADDED_25 = {"depth_std_mm"}  # the tracking law's estimator spread (absent before: 0.0; NaN under the study law)


def _diverging_fields(rep) -> dict[str, int]:  # type: ignore[no-untyped-def]
    """Per field of the derived state: how many messages differ (verify's fields and tolerance)."""
    import math

    from logger.offline.verify import _SKIP, ABS_TOL, REL_TOL
    from schemas import pb

    out: dict[str, int] = {}
    for data, new in zip(rep.run.recorded_derived_data, rep.run.derived, strict=True):
        rec = pb.DerivedState.FromString(data)
        for f in rec.DESCRIPTOR.fields:
            if f.name in _SKIP:
                continue
            a, b = getattr(rec, f.name), getattr(new, f.name)
            if isinstance(a, float):
                same = (math.isnan(a) and math.isnan(b)) or abs(a - b) <= ABS_TOL + REL_TOL * abs(a)
            elif isinstance(a, int | str | bytes):
                same = a == b
            else:  # a repeated field
                same = list(a) == list(b)
            if not same:
                out[f.name] = out.get(f.name, 0) + 1
    return out


def test_a_split_recording_made_before_issues_13_and_16_and_what_differs_in_it() -> None:
    """`tests/data/pre-issue-16/`: `tlog record` of the code before issue 16
    and issue 13 (20 s split every 7 s, a lost GNSS fix, an open pin, a lifted
    depth wheel, an encoder dropout and a stuck potentiometer), made under the
    earlier law and models. It does NOT verify clean today, and this test says
    where, message for message:

    - its configuration has the one ``linkage_speed_mm_s`` that issue 13 split
      into lift and lower speeds: ``tlog verify`` says so and stops (exit 2);
    - with that key dropped (the lift and lower speeds' defaults), its three
      files go through one controller as one session, and all 2000 of its
      valve commands agree: in depth mode the band's middle is the set depth,
      so the law's new target is the old one, and after its one lowering
      correction (15.7 s) the law makes no other;
    - every derived state differs, in the models issue 13 changed (free-body
      weight transfer: dzf, dzr; the rolling radius: the slips) and in what it
      added (``engine_kw``, NaN without EEC1, is 0.0 in a message that predates
      it; the advice); with the study's models configured back, only in what
      it added."""
    import json

    from processing.config import config_from_plain
    from storage.mcap_scan import ScanReport, scan

    files = sorted(PRE.glob("*.mcap"))
    assert len(files) == 3
    r = runner.invoke(app, ["verify", str(PRE)])
    assert r.exit_code == 2 and "control.linkage_speed_mm_s: unknown key" in r.output
    rep0 = ScanReport(str(files[0]))
    for _ in scan(files[0], rep0):
        pass
    plain = json.loads(next(a.data for a in rep0.attachments if a.name == "tlog-config.json"))
    assert plain["control"].pop("linkage_speed_mm_s") == 31.0
    assert "law" not in plain["control"]  # made before issue 25: the study law (``recording_config`` says so too)
    plain["control"]["law"] = "study"
    for models, differing in (
        ({}, MODELS_13 | ADDED_13 | ADDED_25),
        ({"weight_transfer": "published", "rolling_radius_factor": 1.0}, ADDED_13 | ADDED_25),
    ):
        plain["tractor"].update(models)
        rep = verify(files, config_from_plain(plain, source="pre-issue-16"))
        assert rep.run.files == 3 and len(rep.run.commands) == len(rep.run.recorded_commands) == 2000
        assert [c.SerializeToString() for c in rep.run.commands] == rep.run.recorded_command_data
        assert sum(c.correcting for c in rep.run.commands) == 2
        assert len(rep.run.derived) == len(rep.run.recorded_derived_data) == 1000
        assert rep.diverging == 1000 and rep.first is not None and rep.first.channel == "derived/state"
        assert set(_diverging_fields(rep)) == differing
