"""`tlog record --tractor-bus isobus --profile isobus` end to end: the
simulated tractor's ECU alone on a tlog_udp bus across processes (65093,
65096, 65097), a GNSS receiver, nothing of the retrofit; tlog's controller on
the hitch map and the tractor's draft, its command out as 65090; the MCAP
verified bit-exact, the SQLite pass summaries and the exported map saying
which figures they could not compute."""

from __future__ import annotations

import json
import math
from pathlib import Path

from typer.testing import CliRunner

import schemas
from logger.cli import app
from logger.offline.verify import recording_config
from schemas import pb
from storage.mcap_io import META_RECORDING, read_messages, read_metadata

runner = CliRunner()


def test_the_isobus_profile_end_to_end(tmp_path: Path) -> None:
    out = tmp_path / "rec"
    r = runner.invoke(
        app,
        ["record", "--out", str(out), "--tractor-bus", "isobus", "--profile", "isobus", "--duration", "70",
         "--speed", "5", "--passes", "1", "--length", "80", "--no-display", "--log-every", "30", "--no-fsync"],
    )  # fmt: skip
    assert r.exit_code == 0, r.output
    files = sorted(out.glob("*.mcap"))
    assert len(files) == 1
    meta = read_metadata(files[0])[META_RECORDING]
    assert meta["tractor_profile"] == "isobus"
    tr = recording_config(files[0]).tractor  # the configuration verification loads: with the fitted hitch map
    assert tr.profile == "isobus" and len(tr.hitch_map_coeffs) == 3
    keys: dict[str, int] = {}
    commands: list[int] = []
    draft: list[float] = []
    fx: list[float] = []
    derived: list[pb.DerivedState] = []
    for m in read_messages(files[0]):
        key = m.topic.split("/", 2)[2]
        keys[key] = keys.get(key, 0) + 1
        if key == "can/HPTOC":
            j = schemas.decode(pb.J1939Message, m.data)
            commands.append(int(next(s.raw for s in j.signals if s.name == "RearHitchPositionCommand")))
        elif key == "can/RHS":
            j = schemas.decode(pb.J1939Message, m.data)
            draft.append(next(s.value for s in j.signals if s.name == "RearHitchDraft") / 1000.0)
        elif key == "derived/state":
            d = schemas.decode(pb.DerivedState, m.data)
            derived.append(d)
            if d.lowered:
                fx.append(d.fx_kn)
    # the retrofit's chains are absent, not faked: only the GNSS receiver's beside the tractor's own groups
    assert not {k for k in keys if k.endswith("/data")} - {"gnss/data"}, sorted(keys)
    assert keys["can/RHS"] >= 690 and keys["can/WBSD"] >= 690 and keys["can/GBSD"] >= 690
    # a control step (and a derived state) per 65093
    assert abs(keys["derived/state"] - keys["can/RHS"]) <= 5
    # tlog's command went out as 65090 and moved the hitch
    assert len(commands) > 300 and len(set(commands)) > 3
    # the draught is the tractor's draft
    assert abs(sum(fx) / len(fx) - sorted(draft)[len(draft) // 2]) < 15.0
    lowered = [d for d in derived if d.lowered]
    assert lowered and all(math.isnan(d.pitch_deg) and math.isnan(d.sinkage_mm) and math.isnan(d.dzr_kn)
                           and math.isnan(d.slip_front) for d in lowered)  # fmt: skip
    assert all(d.no_depth_wheel for d in lowered)
    assert 0.0 < sum(d.slip_rear for d in lowered) / len(lowered) < 0.3

    v = runner.invoke(app, ["verify", str(files[0])])
    assert v.exit_code == 0, v.output
    assert "agree" in v.output

    db = out / "tlog.sqlite"
    s = runner.invoke(app, ["passes", "show", "1", "--db", str(db), "--format", "json"])
    assert s.exit_code == 0, s.output
    row = json.loads(s.output)[0]
    assert row["tractor_profile"] == "isobus"
    assert "pitch" in row["not_computed"] and "sinkage" in row["not_computed"]
    assert "weight transfer" in row["not_computed"]
    assert abs(row["depth_mm_mean"] - 400.0) < 40.0
    assert row["fx_kn_mean"] > 10.0 and row["slip_rear_mean"] > 0.0
    # not computed: no value, never a zero
    for k in ("dzr_kn_mean", "fy_kn_mean", "aid_mm_mean", "slip_front_mean", "fuel_l", "fuel_l_ha"):
        assert row[k] is None, (k, row[k])
    t = runner.invoke(app, ["passes", "show", "1", "--db", str(db)])
    assert "not computed" in t.output and "65096 wheel-based" in t.output

    ex = tmp_path / "exp"
    e = runner.invoke(app, ["export", str(out), "--out", str(ex), "--format", "gpkg", "--zones", "0"])
    assert e.exit_code == 0, e.output
    assert "tractor profile isobus: not computed" in e.output
    prov = json.loads((ex / "provenance.json").read_text())
    assert prov["tractor_profile"] == "isobus" and "pitch_deg" in prov["not_computed"]
    assert prov["passes"] == 1


def test_the_isobus_profile_needs_the_tractor_bus(tmp_path: Path) -> None:
    r = runner.invoke(app, ["record", "--out", str(tmp_path), "--profile", "isobus", "--duration", "1"])
    assert r.exit_code != 0 and "--tractor-bus isobus" in r.output
    r = runner.invoke(app, ["record", "--out", str(tmp_path), "--profile", "stock", "--duration", "1"])
    assert r.exit_code != 0 and "retrofit or isobus" in r.output
