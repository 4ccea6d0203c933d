"""`tlog record` on a stock tractor whose configuration says [isobus]
hitch_command: it starts `tlog node hitch` (the valve side on the implement
bus) and supervises it, on a ``tlog_udp`` bus with the simulator's own
tractor ECU (fieldsim.ecu, in the yard) standing in for the tractor. tlog's
valve commands reach the tractor as 65090; the tractor's frames and tlog's
commands are recorded; at the end the node is gone (no orphan)."""

from __future__ import annotations

import json
import os
import socket
import threading
import time
import uuid
from pathlib import Path

import can
import numpy as np
import pytest
from typer.testing import CliRunner

import schemas
from fieldsim import SimSpec
from logger.cli import app
from logger.runtime import bus as zbus
from logger.runtime.ecunode import EcuNode
from processing.config import Config, preset_text
from schemas import pb
from storage.mcap_io import read_messages
from trials.hitchmap import calibrate_on_sim

#: a long file: the test command starts it first (tests/conftest.py)
pytestmark = pytest.mark.slow

runner = CliRunner()
MS = 1_000_000


def _loopback() -> str:
    u = uuid.uuid4().int
    return f"239.75.{u % 256}.{1 + (u >> 8) % 254}:{46000 + (u >> 16) % 1000}"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _config(tmp_path: Path, preset: Config, channel: str, hitch_command: bool = True) -> Path:
    hm = calibrate_on_sim(preset, SimSpec())  # the documented drive, on the simulated tractor
    (tmp_path / "hitch-map.json").write_text(json.dumps(hm.as_plain()), encoding="utf-8")
    text = preset_text("mf8480") + (
        f'\n[inputs.can]\ninterface = "tlog_udp"\nchannel = "{channel}"\n'
        f'\n[isobus]\nhitch_command = {str(hitch_command).lower()}\ninterface = "tlog_udp"\n'
        f'channel = "{channel}"\nhitch_map = "hitch-map.json"\n'
    )
    path = tmp_path / "tractor.toml"
    path.write_text(text, encoding="utf-8")
    return path


def _controller(ecu: EcuNode, endpoint: str, volts: float, done: threading.Event) -> None:
    """tlog's controller's stand-in (the stock tractor has none of the chains it runs on): valve
    commands on the recording's bus for 3 s, once the hitch node has asked the tractor for 65033."""
    end = time.monotonic() + 60
    while ecu.ecu.requests == 0 and time.monotonic() < end:
        time.sleep(0.05)
    s = zbus.open_session(zbus.BusConfig(listen=("tcp/127.0.0.1:0",), connect=(endpoint,)))
    pub = zbus.control_publisher(s, zbus.valve_key("mf8480"))
    try:
        for i in range(300):
            pub.put(schemas.encode(pb.ValveCommand(seq=i, t_ns=i * 10 * MS, command_v=volts, active=True)))
            time.sleep(0.01)
    finally:
        s.close()
        done.set()


@pytest.mark.parametrize("processes", [False, True], ids=["in-process", "processes"])
def test_record_on_hardware_starts_and_supervises_the_hitch_node(tmp_path: Path, preset: Config,
                                                                 processes: bool) -> None:  # fmt: skip
    """In-process (the recorder and sensors here, the hitch node supervised beside them) and with
    --processes (every node a supervised process, the hitch node among them)."""
    ch = _loopback()
    cfg = _config(tmp_path, preset, ch)
    ecu_bus = can.Bus(interface="tlog_udp", channel=ch)
    ecu = EcuNode(ecu_bus, preset).start()
    endpoint = f"tcp/127.0.0.1:{_free_port()}"
    volts = float(np.polynomial.polynomial.polyval(10.0, np.asarray(preset.valve.lower_v)))  # alpha 10 deg
    done = threading.Event()
    feeder = threading.Thread(target=_controller, args=(ecu, endpoint, volts, done), daemon=True)
    feeder.start()
    out = tmp_path / "rec"
    try:
        r = runner.invoke(
            app,
            ["record", "--config", str(cfg), "--listen", endpoint, "--duration", "15", "--no-display",
             "--no-fsync", "--out", str(out), "--min-free", "0", "--no-info", "--no-summary",
             *(["--processes"] if processes else [])],
        )  # fmt: skip
        feeder.join(5)
    finally:
        ecu.close()
        ecu_bus.shutdown()
    assert r.exit_code == 0, r.output
    assert done.is_set()
    if not processes:
        assert "the hitch command: `tlog node hitch`" in r.output
    # the tractor heard tlog's commands from its claimed address, as the map has them, and obeyed
    assert len(ecu.commands) > 10, (r.output, (out / "nodes" / "hitch.log").read_text())
    assert {src for _t, _d, src in ecu.commands} == {0x80}
    assert {d[1] for _t, d, _s in ecu.commands} == {round(_pct(tmp_path, 10.0) / 0.4)}
    assert ecu.ecu.commands > 10
    # supervised: its status written, and it did not outlive the recording
    nodes = {n["name"]: n for n in json.loads((out / "nodes" / "status.json").read_text(encoding="utf-8"))}
    node = nodes["hitch"]
    assert node["restarts"] == 0 and (processes or set(nodes) == {"hitch"})
    try:
        os.kill(int(node["pid"]), 0)
        alive = True
    except ProcessLookupError:
        alive = False
    assert not alive
    # the recording: the tractor's hitch status and tlog's command each on its own key, the valve side's events
    (rec,) = sorted(out.glob("*.mcap"))
    keys: dict[str, int] = {}
    kinds: list[str] = []
    for m in read_messages(rec):
        k = m.topic.split("/", 2)[2]
        keys[k] = keys.get(k, 0) + 1
        if k == "event/valve":
            kinds.append(pb.EventKind.Name(schemas.decode(pb.Event, m.data).kind))
    assert keys.get("can/RHS", 0) > 50 and keys.get("can/HPTOC", 0) > 10
    assert "VALVE_ENGAGED" in kinds  # the hitch command engaged (and, the commands stopping, handed back)


def _pct(tmp_path: Path, alpha_deg: float) -> float:
    from processing.hitchmap import HitchMap

    hm = HitchMap.from_plain(json.loads((tmp_path / "hitch-map.json").read_text(encoding="utf-8")))
    return float(hm.pct_for_alpha(alpha_deg))


def test_without_hitch_command_no_hitch_node_runs(tmp_path: Path, preset: Config) -> None:
    ch = _loopback()
    cfg = _config(tmp_path, preset, ch, hitch_command=False)
    ecu_bus = can.Bus(interface="tlog_udp", channel=ch)
    ecu = EcuNode(ecu_bus, preset).start()
    out = tmp_path / "rec"
    try:
        r = runner.invoke(
            app,
            ["record", "--config", str(cfg), "--duration", "3", "--no-display", "--no-fsync", "--out", str(out),
             "--min-free", "0", "--no-info", "--no-summary"],
        )  # fmt: skip
    finally:
        ecu.close()
        ecu_bus.shutdown()
    assert r.exit_code == 0, r.output
    assert ecu.ecu.requests == 0 and ecu.commands == []  # nobody asked for 65033 or commanded
    assert not (out / "nodes").exists() and "tlog node hitch" not in r.output
