"""The rolling-radius tracker's cost on the controller's path.

    .venv/bin/python benchmarks/rolling.py [--json] [--quick]

The input is a simulated session (4 passes of 60 m; --quick: 2 of 25 m),
its chain payloads decoded as the controller node decodes them and taken by
:class:`processing.rolling.RadiusTracker` one block at a time, as
``feed_calibrated`` does inside the controller node's lock. Every second of
encoder samples (1,000) the tracker runs its headland check over them (the
flush); the other blocks only keep the latest values.

Figures (the thread's own CPU time, ``time.thread_time``: on a shared
machine the wall time is the other processes'):
- flush_p50_ms, flush_max_ms: one flush, the block that ends a second of
  encoder samples. The lock holds the valve's next command for as long.
- take_other_us: a block that does not flush (mean).
- tracker_share_pct: the tracker's CPU time per second of samples.
"""

from __future__ import annotations

import time

import numpy as np
from _common import parse, report

import schemas
from fieldsim import FieldSpec, SimSpec
from logger.offline.simfile import simulated_messages
from processing.config import load_preset
from processing.rolling import RadiusTracker
from schemas.codec import decode_values
from trials.slip import with_rear_radius


def main() -> None:
    args = parse(__doc__ or "")
    passes, length = (2, 25.0) if args.quick else (4, 60.0)
    spec = SimSpec(seed=33, field=FieldSpec(passes=passes, length_m=length))
    cfg = with_rear_radius(load_preset("mf8480"), 1.08 * spec.tyres.rear_rolling_radius_mm)
    blocks = []
    for m in simulated_messages(cfg, spec, 900.0, "t1"):
        parts = m.key.split("/")
        if parts[-1] == "data" and parts[2] in schemas.CHAIN_TYPES:
            blocks.append(decode_values(parts[2], m.payload))
    best: tuple[list[float], list[float], float] | None = None
    for _ in range(3):  # the best of three (the least disturbed by the other processes)
        tr = RadiusTracker(cfg)
        flush, other = [], []
        for b in blocks:
            before = tr._n  # the samples waiting: a flush empties them
            t0 = time.thread_time()
            tr.take(b)
            dt = time.thread_time() - t0
            (flush if b.chain == "encoders" and tr._n < before + b.n else other).append(dt)
        total = sum(flush) + sum(other)
        if best is None or total < best[2]:
            best = (flush, other, total)
    assert best is not None
    flush, other, total = best
    span_s = (blocks[-1].t_end_ns - blocks[0].t0_ns) / 1e9
    rows = [
        ("flush_p50_ms", 1e3 * float(np.median(flush)), "info", ""),
        ("flush_max_ms", 1e3 * float(np.max(flush)), "info", ""),
        ("flushes", float(len(flush)), "info", ""),
        ("take_other_us", 1e6 * float(np.mean(other)), "info", ""),
        ("tracker_share_pct", 100.0 * total / span_s, "info", ""),
    ]
    report("Rolling-radius tracker on the controller's path (thread CPU time)", rows, args.json)


if __name__ == "__main__":
    main()
