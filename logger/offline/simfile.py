"""A recording of the simulated tractor made without the bus: what ``tlog
record`` makes of the same field, deterministic and as fast as the CPU allows.

The loop is the live one, node for node, in one thread: the simulated
tractor (``logger.runtime.sources.sim``: the simulator run in chunks, its
blocks delivered tick by tick) delivers each 10 ms of raw blocks (the
configured block sizes, in the order its sensor node publishes them); each
chain's publisher calibrates and encodes its block; the recorder writes it;
the controller takes the payload decoded as it arrives over the bus (float32
values) and its valve command, derived state and events follow the block that
made them; the simulated valve applies each command, decoded, at its own
sample time. Log times are the recording clock of ``tlog record`` on the
simulated tractor (simulated time from the simulator's epoch) as it reads
when the messages of a tick arrive: the tick's last sample time. Benchmarks
and tests use it for long recordings; ``tlog verify`` finds them clean, and a
``tlog record`` of the same field and seed holds the same sensor messages."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import schemas
from fieldsim import SimSpec
from fieldsim.rig import SimRig
from logger.runtime import bus
from logger.runtime.record import (
    RecordOptions,
    RecordSummary,
    open_passlog,
    open_sink,
    passlog_summary,
    recording_metadata,
)
from logger.runtime.recorder import Recorder
from logger.runtime.sources.sim import sim_chunk
from processing.blocks import ChainBlock, ChainCalibrator, RawBlock
from processing.config import Config
from processing.controller import ControllerCore
from processing.rolling import feed_calibrated, with_radius_tracker
from schemas import pb
from schemas.codec import command_to_msg, decode_values, derived_to_msg, encode_block, event_to_msg

#: the source name the simulated tractor's publishers put into each block
SOURCE = "sim"


@dataclass(frozen=True)
class SimMessage:
    key: str
    payload: bytes
    log_ns: int
    #: tlog channel samples the message carries (0 for controller outputs)
    channel_samples: int


def simulated_messages(config: Config, spec: SimSpec, duration_s: float, tractor: str) -> Iterator[SimMessage]:
    """Every message of a simulated session in the order the recorder of
    ``tlog record`` receives them when every node keeps up; log times on the
    simulator's UTC clock."""
    rig = SimRig(config, spec, chunk=sim_chunk(config, spec))
    cals = {c: ChainCalibrator(config, c, tractor, SOURCE) for c in config.chains if c != "gnss"}
    core = with_radius_tracker(ControllerCore(config, tractor))
    keys = {c: bus.chain_key(tractor, c) for c in config.chains}
    vk, dk, ek = bus.valve_key(tractor), bus.derived_key(tractor), bus.event_key(tractor, "controller")
    seq = {"valve": 0, "derived": 0, "event": 0}
    gnss_seq = 0
    end_ns = int(duration_s * 1e9)
    t_ns = 0
    while not rig.finished and t_ns < end_ns:
        _truth, ticks = rig.advance_ticks()
        # the chunk's ticks as the sensor node delivers them (up to the duration, as the live source stops)
        delivered = []
        for tick in ticks:
            if t_ns >= end_ns:
                break
            t_ns = tick.t_end_ns
            delivered.append(tick)
        # each chain's publisher calibrates the chunk's blocks together, as the live sensor node does
        by_chain: dict[str, list[RawBlock]] = {}
        for tick in ticks:
            for raw in tick.blocks:
                if raw.gnss is None:
                    by_chain.setdefault(raw.chain, []).append(raw)
        ready = {id(r): b for c, rs in by_chain.items() for r, b in zip(rs, cals[c].calibrate_many(rs), strict=True)}
        sent: list[tuple[int, ChainBlock, bytes]] = []
        for tick in delivered:
            for raw in tick.blocks:
                if raw.gnss is not None:
                    block = ChainBlock("gnss", gnss_seq, raw.t0_ns, raw.period_ns, 1, SOURCE, tractor, gnss=raw.gnss)
                    gnss_seq += 1
                else:
                    block = ready[id(raw)]
                sent.append((spec.start_utc_ns + tick.t_end_ns, block, encode_block(block)))
        # the controller takes the blocks as the bus delivers them: decoded from their payloads
        got = [
            decode_values(b.chain, p) for _t, b, p in sent
        ]
        commands: list[pb.ValveCommand] = []
        for (log_ns, block, payload), out in zip(sent, feed_calibrated(core, got), strict=True):
            yield SimMessage(keys[block.chain], payload, log_ns, block.n * len(block.channels))
            for c in out.commands:
                data = schemas.encode(command_to_msg(c, tractor, seq["valve"]))
                seq["valve"] += 1
                commands.append(schemas.decode(pb.ValveCommand, data))
                yield SimMessage(vk, data, log_ns, 0)
            for d in out.derived:
                yield SimMessage(dk, schemas.encode(derived_to_msg(d, tractor, seq["derived"])), log_ns, 0)
                seq["derived"] += 1
            for e in out.events:
                yield SimMessage(ek, schemas.encode(event_to_msg(e, tractor, seq["event"])), log_ns, 0)
                seq["event"] += 1
        # the simulated valve: each command as it arrives, at its own sample time (logger.runtime.valve.ValveNode)
        for cmd in commands:
            rig.sim.valve_command(cmd.t_ns, cmd.command_v, cmd.active)


def write_simulated_recording(
    config: Config,
    spec: SimSpec,
    duration_s: float,
    options: RecordOptions,
    tractor: str = "mf8480",
    messages: Callable[[SimMessage], None] | None = None,
) -> RecordSummary:
    """Record a simulated session through the recorder into ``options.out_dir``."""
    extra = {"sim_seed": str(spec.seed), "sim_hitch": spec.hitch.mode}
    meta = recording_metadata(config, tractor, options, "sim-offline", spec.start_utc_ns, extra)
    sink = open_sink(config, tractor, options)
    # the pass log writes as it goes, in this thread: the file and the rows come out deterministic
    passlog = open_passlog(config, tractor, options, meta, background=False)
    rec = Recorder(tractor, sink, meta, passlog)
    sink.open(spec.start_utc_ns)
    try:
        for m in simulated_messages(config, spec, duration_s, tractor):
            rec.ingest(m.key, m.payload, m.log_ns)
            if messages is not None:
                messages(m)
    finally:
        rec.close()
        if passlog is not None:
            passlog.close()
    on_disk = sum(p.stat().st_size for p in sink.files if Path(p).exists())
    return RecordSummary(
        list(sink.files),
        rec.counts(),
        rec.totals(),
        sink.stop_reason or "",
        rec.error or "",
        on_disk,
        **passlog_summary(options, passlog, rec.observer_error),
    )
