"""`tlog can depth-check` on a real recording of the simulated isobus profile:
the simulated technician's probe readings (`tlog record --sim-depth-check`)
fitted against the recording's IID and draught, bad rows reported by line."""

from __future__ import annotations

import json
from datetime import UTC, datetime, timedelta
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

import schemas
from logger.cli import app
from schemas import pb
from storage.mcap_io import read_messages

runner = CliRunner()


@pytest.fixture(scope="module")
def recording(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("dc") / "rec"
    r = runner.invoke(
        app,
        ["record", "--out", str(out), "--tractor-bus", "isobus", "--profile", "isobus", "--speed", "0", "--seed",
         "71", "--passes", "2", "--length", "80", "--no-display", "--no-info", "--no-fsync",
         "--sim-depth-check", "6", "--sim-depth-check-passes", "2"],
    )  # fmt: skip
    assert r.exit_code == 0, r.output
    assert "simulated depth check: 12 readings" in r.output
    return out


def _states(rec: Path) -> np.ndarray:
    rows = []
    for f in rec.glob("*.mcap"):
        for m in read_messages(f):
            if m.topic.endswith("/derived/state"):
                d = schemas.decode(pb.DerivedState, m.data)
                rows.append((d.t_ns, d.iid_mm, d.fx_kn, d.lowered))
    return np.array(sorted(rows), dtype=float)


def test_fits_the_simulated_depth_check(recording: Path) -> None:
    csv = recording / "depth-check.csv"
    r = runner.invoke(app, ["can", "depth-check", str(recording), str(csv), "--json"])
    assert r.exit_code == 0, r.output
    got = json.loads(r.output)
    assert got["readings"] == 12 and got["rejected"] == [] and got["model"] == "zero"
    # each reading matched to the recording's own derived state in work around its time
    s = _states(recording)
    lines = [ln for ln in csv.read_text().splitlines() if ln[:1].isdigit()]
    for ln, rd in zip(lines, got["readings_detail"], strict=True):
        t, depth = (int(x) for x in ln.split(","))
        assert rd["t_ns"] == t and rd["depth_mm"] == depth
        near = s[(np.abs(s[:, 0] - t) <= 0.5e9) & (s[:, 3] > 0)]
        assert rd["iid_mm"] == pytest.approx(near[:, 1].mean(), rel=1e-5)
        assert rd["fx_kn"] == pytest.approx(near[:, 2].mean(), rel=1e-5)
    x = np.array([d["fx_kn"] for d in got["readings_detail"]])
    y = np.array([d["iid_mm"] - d["depth_mm"] for d in got["readings_detail"]])
    assert got["compliance_mm_kn"] == pytest.approx(float(x @ y / (x @ x)), rel=1e-9)
    # the simulated tine's effective compliance on this profile is small: a reading's wander is tens of mm
    assert 0.0 < got["se_mm_kn"] < 1.0 and abs(got["compliance_mm_kn"]) < 2.0
    assert got["toml"] == f"tine_compliance_mm_kn = {got['compliance_mm_kn']:.3f}"
    text = runner.invoke(app, ["can", "depth-check", str(recording), str(csv)])
    assert text.exit_code == 0, text.output
    assert f"    {got['toml']}" in text.output and "12 readings used, 0 left out" in text.output
    assert f"+- {got['se_mm_kn']:.3f} mm/kN" in text.output
    off = runner.invoke(app, ["can", "depth-check", str(recording), str(csv), "--model", "offset", "--json"])
    assert off.exit_code == 0, off.output
    assert json.loads(off.output)["offset_se_mm"] > 0.0


def test_bad_rows_are_reported_by_line_and_never_used(recording: Path, tmp_path: Path) -> None:
    good = [ln for ln in (recording / "depth-check.csv").read_text().splitlines() if ln[:1].isdigit()]
    t0 = int(good[0].split(",")[0])
    s = _states(recording)
    lifted = int(s[(s[:, 3] == 0) & (s[:, 0] > s[0, 0] + 2e9)][0, 0])  # the implement out of work
    # a technician notes the wall clock: the UTC time the recording received the state at t0 (the simulator's
    # sample clock starts at 0; its receipt times are UTC from the simulated start)
    near = min(
        ((abs(d.t_ns - t0), m.log_time_ns - d.t_ns) for f in recording.glob("*.mcap") for m in read_messages(f)
         if m.topic.endswith("/derived/state") for d in [schemas.decode(pb.DerivedState, m.data)]),
    )  # fmt: skip
    log_t0 = t0 + near[1]
    assert near[0] <= 500_000_000 and near[1] > 10**18  # a state within the window; receipt times a real date
    utc = (datetime(1970, 1, 1, tzinfo=UTC) + timedelta(microseconds=log_t0 // 1000)).isoformat()
    rows = [
        "# a technician's sheet", "utc,t_ns,depth_mm", f",{good[1]}", f"{utc},,410", ",abc,400", f",{t0},deep",
        f",{t0},-20", f",{int(s[-1, 0]) + 10**10},400", f",{lifted},400", "yesterday,,400",
        *[f",{g}" for g in good[2:]],
    ]  # fmt: skip
    csv = tmp_path / "checks.csv"
    csv.write_text("\n".join(rows) + "\n")
    r = runner.invoke(app, ["can", "depth-check", str(recording), str(csv), "--json"])
    assert r.exit_code == 0, r.output
    got = json.loads(r.stdout)
    bad = {b["line"]: b["why"] for b in got["rejected"]}
    assert sorted(bad) == [5, 6, 7, 8, 9, 10]
    assert "is not a time" in bad[5] and "is not a number" in bad[6] and "not a depth" in bad[7]
    assert "after the recording" in bad[8] and "not in work" in bad[9] and "is not a time" in bad[10]
    for n in bad:
        assert f"{csv}:{n}: left out:" in r.stderr
    used = [d["line"] for d in got["readings_detail"]]
    assert used == [3, 4, *range(11, 11 + len(good) - 2)]
    # the utc row put on the sample clock: t0, but for the receipt delay (a wall-clock note is good to a second)
    assert abs(got["readings_detail"][1]["t_ns"] - t0) < 250_000_000 and got["readings_detail"][1]["depth_mm"] == 410.0


def test_too_few_readings_and_a_csv_without_its_columns_are_refused(recording: Path, tmp_path: Path) -> None:
    good = [ln for ln in (recording / "depth-check.csv").read_text().splitlines() if ln[:1].isdigit()]
    few = tmp_path / "few.csv"
    few.write_text("t_ns,depth_mm\n" + "\n".join(good[:3]) + "\n")
    r = runner.invoke(app, ["can", "depth-check", str(recording), str(few)])
    assert r.exit_code == 1
    assert "cannot fit the compliance: 3 usable readings: at least 5 are needed" in r.stderr
    cols = tmp_path / "cols.csv"
    cols.write_text("time,depth\n1,400\n")
    r = runner.invoke(app, ["can", "depth-check", str(recording), str(cols)])
    assert r.exit_code == 2 and "the header must name depth_mm and t_ns or utc" in r.stderr


def test_export_maps_the_recording_again_with_the_fitted_compliance(recording: Path, tmp_path: Path) -> None:
    """`tlog export --tine-compliance`: a larger compliance reads the tine shallower, so the index is higher."""
    import pyogrio
    from pyogrio.raw import read

    means = {}
    for c in ("0.0", "1.5"):
        r = runner.invoke(app, ["export", str(recording), "--out", str(tmp_path / c), "--format", "gpkg", "--zones",
                                "0", "--tine-compliance", c])  # fmt: skip
        assert r.exit_code == 0, r.output
        gpkg = tmp_path / c / "field.gpkg"
        info = pyogrio.read_info(gpkg, layer="cells")
        col = dict(zip(info["fields"], read(gpkg, layer="cells")[3], strict=True))
        means[c] = float(np.nanmean(np.asarray(col["resistance_kn"], float)))
        assert f"{float(c):.3f} mm/kN" in (tmp_path / c / "provenance.json").read_text()
    assert means["1.5"] > means["0.0"] * 1.05
    # outside [implement]'s range, or not a number: refused, naming the option
    for c in ("nan", "25"):
        r = runner.invoke(app, ["export", str(recording), "--out", str(tmp_path / "bad"), "--tine-compliance", c])
        assert r.exit_code == 2 and "--tine-compliance" in r.output, r.output
        assert not (tmp_path / "bad" / "field.gpkg").exists()
