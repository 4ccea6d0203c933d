"""The operator display: what it shows and what its keys ask for."""

from __future__ import annotations

from pathlib import Path

from rich.console import Console

import schemas
from logger.runtime.display import Health, key_request, render, status_line
from logger.runtime.recorder import Recorder
from schemas import pb
from storage.mcap_io import WriterOptions
from storage.recording import SplitMcapSink


def _recorder(tmp_path: Path) -> Recorder:
    sink = SplitMcapSink(tmp_path, "r", WriterOptions(fsync=False, schema_for=schemas.schema_for))
    sink.open(0)
    rec = Recorder("t", sink)
    d = pb.DerivedState(
        seq=1,
        t_ns=5,
        fx_kn=35.6,
        depth_mm=371.0,
        aid_mm=372.0,
        iid_mm=369.0,
        pitch_deg=-0.4,
        slip_front=0.081,
        slip_rear=0.112,
        dbp_kw=41.2,
        pde=0.62,
        fuel_l_h=21.5,
        fuel_l_ha=13.9,
        work_rate_ha_h=1.55,
        speed_m_s=1.3,
        work_mode="depth",
        set_depth_mm=400,
        enabled=True,
        lowered=True,
    )
    d.advice.append("rear slip 11 %: add ballast")
    d.active_faults.append("AID")
    rec.ingest("tlog/t/derived/state", schemas.encode(d), 10)
    rec.ingest("tlog/t/control/valve", schemas.encode(pb.ValveCommand(seq=0, command_v=4.31, holding=True)), 11)
    return rec


def test_screen_shows_the_operator_figures(tmp_path: Path) -> None:
    rec = _recorder(tmp_path)
    c = Console(record=True, width=130)
    health = Health(
        rates_hz={"tlog/t/pots/data": 100.0},
        gaps=1,
        missing=3,
        rejected=0,
        file_bytes=2 << 20,
        free_bytes=5 << 30,
        file_name="x.mcap",
        elapsed_s=12,
    )
    c.print(render(rec, health, "tlog"))
    text = c.export_text()
    for s in (
        "depth",
        "371 mm",
        "380 … 420 mm",
        "35.6 kN",
        "8.1 / 11.2 %",
        "41.2 kW",
        "0.62",
        "21.5 L/h",
        "13.9 L/ha",
        "1.55 ha/h",
        "add ballast",
        "AID",
        "holding",
        "pots 100/s",
        "gaps 1 (3 messages)",
        "x.mcap 2.0 MiB",
        "5.0 GiB",
        "4.31 V",
        "-0.40 °",
    ):
        assert s in text, s
    line = status_line(rec, Health(rates_hz={}, gaps=0, missing=0, rejected=0, file_bytes=0, free_bytes=0))
    assert "depth 371 mm" in line and "faults AID" in line


def test_keys_ask_for_the_next_mode_depth_and_on_off(tmp_path: Path) -> None:
    rec = _recorder(tmp_path)
    assert key_request("m", rec) == {"work_mode": "work-rate"}
    assert key_request("+", rec) == {"set_depth_mm": 410.0}
    assert key_request("-", rec) == {"set_depth_mm": 390.0}
    assert key_request("c", rec) == {"enabled": False}
    assert key_request("x", rec) is None


def test_the_screen_says_which_radius_and_ground_speed_slip_uses(tmp_path: Path) -> None:
    from processing.rolling import RadiusState

    sink = SplitMcapSink(tmp_path, "r", WriterOptions(fsync=False, schema_for=schemas.schema_for))
    sink.open(0)
    start = RadiusState(968.6, 737.5, "stored", 3, 0.001, 0.9, "ground")
    rec = Recorder("t", sink, {"rolling_radius": start.text()})
    rec.ingest("tlog/t/derived/state", schemas.encode(pb.DerivedState(seq=1, t_ns=5, slip_rear=0.1)), 10)

    def screen() -> str:
        c = Console(record=True, width=160)
        c.print(render(rec, Health(), "tlog"))
        return c.export_text()

    assert "slip uses" in screen() and "r 969/738 mm (stored calibration); ground speed: radar/ground wheel" in screen()
    st = RadiusState(969.2, 738.0, "calibrated", 2, 0.0007, 0.93, "ground")
    ev = pb.Event(seq=0, t_ns=8, kind=pb.SETTINGS_CHANGED, channel="rolling_radius", text=st.text())
    rec.ingest("tlog/t/event/controller", schemas.encode(ev), 12)
    assert "r 969/738 mm (calibrated, 2 headland(s), confidence 0.93)" in screen()
    assert "[r 969/738 mm (calibrated" in status_line(rec, Health())


def test_screen_says_when_the_depth_runs_without_a_depth_wheel(tmp_path: Path) -> None:
    health = Health(rates_hz={}, gaps=0, missing=0, rejected=0, file_bytes=0, free_bytes=5 << 30,
                    file_name="x.mcap", elapsed_s=1)
    for flag in (False, True):
        sink = SplitMcapSink(tmp_path / str(flag), "r", WriterOptions(fsync=False, schema_for=schemas.schema_for))
        sink.open(0)
        rec = Recorder("t", sink)
        d = pb.DerivedState(seq=1, t_ns=5, depth_mm=398.0, work_mode="depth", set_depth_mm=400, enabled=True,
                            lowered=True, depth_std_mm=6.0, no_depth_wheel=flag)
        rec.ingest("tlog/t/derived/state", schemas.encode(d), 10)
        c = Console(record=True, width=130)
        c.print(render(rec, health, "tlog"))
        assert ("IID and the last compliance" in c.export_text()) is flag
