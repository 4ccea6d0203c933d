"""A simulated tractor of the fleet: the live loop, its recorder writing
locally, and the fleet agent beside it, on one Zenoh session that is the
tractor's own router connected up to the office (what ``tlog record
--connect ... --user ... --password-file ... --tractor X`` runs)."""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field
from typing import Any

from fieldsim import SimSpec
from logger.fleet.agent import FleetAgent
from logger.fleet.sync import SyncReport
from logger.runtime.bus import BusConfig
from logger.runtime.clock import FollowClock
from logger.runtime.record import RecordOptions, RecordSession, RecordSummary
from logger.runtime.session import LiveSim
from processing.config import Config


@dataclass
class FleetRun:
    summary: RecordSummary
    syncs: list[SyncReport] = field(default_factory=list)
    final: SyncReport | None = None


def record_simulated(
    config: Config,
    spec: SimSpec,
    tractor: str,
    bus_config: BusConfig,
    options: RecordOptions,
    *,
    speed: float = 4.0,
    duration_s: float | None = None,
    sync_every_s: float | None = 30.0,
    final_sync: bool = True,
    stop: threading.Event | None = None,
    **sync_options: Any,
) -> FleetRun:
    """Record the simulated tractor (``duration_s`` of simulated time, or the
    whole field) with the fleet agent beside the recorder; then one last sync
    of everything finished (``final_sync``)."""
    with LiveSim(config, spec, speed=speed, bus_config=bus_config, tractor=tractor) as live:
        sim = live.source
        clock = FollowClock(spec.start_utc_ns, lambda: sim.sim_t_ns)
        rs = RecordSession(live.sessions[0], config, tractor, options, clock, "sim", {"sim_seed": str(spec.seed)})
        agent = FleetAgent(
            live.sessions[0],
            tractor,
            options.out_dir,
            options.db,
            sink=rs.sink,
            session_id=rs.recorder.metadata["session_id"],
            sync_every_s=sync_every_s,
            **sync_options,
        )
        rs.start()
        if duration_s is not None:
            sim.duration_ns = int(duration_s * 1e9)
        live.start()
        assert live.sensors is not None
        while not live.sensors.finished.wait(0.1) and not rs.stopped:
            if stop is not None and stop.is_set():
                break
        live.sensors.close()
        time.sleep(0.05)
        summary = rs.stop()
        run = FleetRun(summary)
        agent.close()
        run.syncs = list(agent.reports)
        if final_sync:
            run.final = agent.client.run()
        agent.client.close()
    return run
