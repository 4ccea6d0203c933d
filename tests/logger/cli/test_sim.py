"""`tlog sim run` and `tlog sim compare` through the CLI."""

from __future__ import annotations

import json

from typer.testing import CliRunner

from logger.cli import app

runner = CliRunner()
KEYS = {
    "hitch",
    "set_depth_mm",
    "depth_mean_mm",
    "depth_std_mm",
    "in_band_share",
    "draught_mean_kn",
    "draught_std_kn",
    "drawbar_energy_kwh_per_ha",
    "fuel_l_per_ha",
}


def test_sim_run_prints_a_summary(endpoint: str) -> None:
    r = runner.invoke(
        app,
        [
            "sim",
            "run",
            "--duration",
            "12",
            "--speed",
            "0",
            "--passes",
            "1",
            "--length",
            "30",
            "--listen",
            endpoint,
            "--format",
            "json",
        ],
    )
    assert r.exit_code == 0, r.output
    s = json.loads(r.output)
    assert s["sim_time_s"] >= 12.0 and s["published"]["pots"] >= 1200
    assert s["commands"] > 0


def test_sim_run_with_a_fault_lists_it(endpoint: str) -> None:
    r = runner.invoke(
        app,
        [
            "sim",
            "run",
            "--duration",
            "14",
            "--speed",
            "1.5",
            "--passes",
            "1",
            "--length",
            "40",
            "--fault",
            "pin_open@11+1",
            "--listen",
            endpoint,
        ],
    )
    assert r.exit_code == 0, r.output
    assert "faults raised: 1" in r.output and "LLP" in r.output


def test_sim_run_rejects_a_bad_fault() -> None:
    r = runner.invoke(app, ["sim", "run", "--fault", "meteor@1+1"])
    assert r.exit_code != 0 and "KIND@START+DURATION" in r.output


def test_sim_compare_json_on_a_small_field() -> None:
    r = runner.invoke(app, ["sim", "compare", "--passes", "1", "--length", "60", "--format", "json"])
    assert r.exit_code == 0, r.output
    rows = json.loads(r.stdout)
    assert [row["hitch"] for row in rows] == [
        "position",
        "draught",
        "mixed",
        "tlog-work-rate",
        "tlog-fuel",
        "tlog-depth",
    ]
    for row in rows:
        assert set(row) >= KEYS
    tractor = {row["hitch"]: row for row in rows}
    for h in ("position", "draught", "mixed"):
        assert abs(tractor[h]["depth_mean_mm"] - 400.0) <= 5.0, tractor[h]
    assert tractor["tlog-fuel"]["drawbar_energy_kwh_per_ha"] < tractor["draught"]["drawbar_energy_kwh_per_ha"]
