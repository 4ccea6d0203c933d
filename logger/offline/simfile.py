"""A recording of the simulated tractor made without the bus: the closed loop
(simulated chains -> calibrators -> controller -> valve) in simulated time,
every message encoded as the live nodes encode it and written through the
recorder, so the file is what ``tlog record`` would have made of the same
field, only deterministic and as fast as the CPU allows. Benchmarks and tests
use it for long recordings."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import schemas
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
from processing.blocks import ChainBlock, ChannelData
from processing.closedloop import fast_config, run
from processing.config import Config
from processing.simrig import UTC_EPOCH_NS
from processing.simulator import SimSpec
from schemas.codec import block_to_msg, command_to_msg, derived_to_msg, event_to_msg

#: receipt after the block's last sample: what the bus adds on loopback, about
RECEIPT_DELAY_NS = 200_000


@dataclass(frozen=True)
class SimMessage:
    key: str
    payload: bytes
    log_ns: int
    #: tlog channel samples the message carries (0 for controller outputs)
    channel_samples: int


def _split(b: ChainBlock, k: int, seq: dict[str, int]) -> Iterator[ChainBlock]:
    """A long block as the publisher's blocks of ``k`` samples, numbered on."""
    if b.chain == "gnss" or b.n <= k:
        b.seq = seq.get(b.chain, 0)
        seq[b.chain] = b.seq + 1
        yield b
        return
    for i in range(0, b.n, k):
        j = min(b.n, i + k)
        part = ChainBlock(
            b.chain,
            seq.get(b.chain, 0),
            b.t0_ns + i * b.period_ns,
            b.period_ns,
            j - i,
            b.source,
            b.tractor,
            supply_v=b.supply_v,
            excitation_v=b.excitation_v,
        )
        seq[b.chain] = part.seq + 1
        for name, c in b.channels.items():
            part.channels[name] = ChannelData(
                c.name, c.unit, c.raw_unit, c.raw_scale, c.raw_offset, c.counts[i:j], c.value[i:j], c.flags[i:j]
            )
        yield part


def simulated_messages(config: Config, spec: SimSpec, duration_s: float, tractor: str) -> Iterator[SimMessage]:
    """Every message of a simulated session, in the order the bus would carry
    them; log times on the simulator's UTC clock.

    The loop runs on 250-sample blocks (as ``sim compare`` does, 40 times
    faster than 10-sample ones; see ``processing.closedloop.fast_config``) and
    the chains' blocks are then cut to the configured block size, so the file
    carries the messages the publishers would have sent."""
    seq = {"valve": 0, "derived": 0, "event": 0}
    chain_seq: dict[str, int] = {}
    end_ns = int(duration_s * 1e9)
    vk, dk, ek = bus.valve_key(tractor), bus.derived_key(tractor), bus.event_key(tractor, "controller")
    fast = fast_config(config)
    for step in run(fast, spec, use_tlog=True, until=lambda tr: int(tr.t_ns[-1]) >= end_ns - 1_000_000):
        for big in step.blocks:
            big.tractor = tractor
            for b in _split(big, config.chains[big.chain].block_samples, chain_seq):
                t = UTC_EPOCH_NS + b.t0_ns + b.n * b.period_ns + RECEIPT_DELAY_NS
                yield SimMessage(
                    bus.chain_key(tractor, b.chain), schemas.encode(block_to_msg(b)), t, b.n * len(b.channels)
                )
        out = step.outputs
        for key, name, items, encode in (
            (vk, "valve", out.commands, command_to_msg),
            (dk, "derived", out.derived, derived_to_msg),
            (ek, "event", out.events, event_to_msg),
        ):
            for item in items:
                msg = encode(item, tractor, seq[name])  # type: ignore[arg-type]
                yield SimMessage(key, schemas.encode(msg), UTC_EPOCH_NS + item.t_ns + RECEIPT_DELAY_NS, 0)
                seq[name] += 1


def write_simulated_recording(
    config: Config,
    spec: SimSpec,
    duration_s: float,
    options: RecordOptions,
    tractor: str = "mf8480",
    messages: Callable[[SimMessage], None] | None = None,
) -> RecordSummary:
    """Record a simulated session through the recorder into ``options.out_dir``."""
    meta = recording_metadata(config, tractor, options, "sim-offline", UTC_EPOCH_NS, {"sim_seed": str(spec.seed)})
    sink = open_sink(config, tractor, options)
    # the pass log writes as it goes, in this thread: the file and the rows come out deterministic
    passlog = open_passlog(config, tractor, options, meta, background=False)
    rec = Recorder(tractor, sink, meta, passlog)
    sink.open(UTC_EPOCH_NS)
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
