"""Model and controller benchmarks on the controller's own path.

    .venv/bin/python benchmarks/models.py [--json] [--quick]

The input is a simulated session (two minutes; 20 s with --quick) made as
``tlog record`` makes it (``logger.offline.simfile``: every chain in its
configured blocks, in the order the controller receives them), its chain
payloads decoded as the controller node decodes them. Nothing here calls a
model directly: every figure is ``processing.controller.ControllerCore``
taking those blocks.

Figures:
- chain_msamples_per_s: the model chain (``processing.chain``'s
  ``depth_inputs`` and ``evaluate``, the functions the controller calls) as
  the controller calls them when it verifies a recording (``tlog verify``'s
  path, ``logger.offline.verify.feed``): potentiometer samples the controller
  took over the time spent inside those two functions. Target >= 5 million/s.
  chain_live_msamples_per_s: the same functions as the live node calls
  them, one 10-sample block at a time (the per-call cost a live block pays).
- controller_msamples_per_s: the whole controller on that path (every chain's
  blocks: fault checks, models, smoothing, the law, derived state), pots
  samples over wall time. Its multiple of real time is controller_x_real_time.
- step_<law>_p50_us, step_<law>_p99_us: one control step's own cost, from
  the step's start to its command (the estimator and preview of
  ``tracking``, the law), one block at a time as the live node feeds it.
  Budget p99 <= 1 ms.
- block_<law>_p50_us, block_<law>_p99_us: a potentiometer block's command
  latency (10 samples, one control step) from ``feed`` to the command the
  node publishes first: the fault checks, models and smoothing before the
  step as well. Budget p99 <= 1 ms. (The derived state and the advice come
  after the command: live_block_us.) Both in the thread's own CPU time
  (``time.thread_time``): on a shared machine the wall time's p99 is the
  other processes' (wall_step_tracking_p99_us, wall_block_<law>_p99_us).
- live_block_us: one potentiometer block (10 samples) through
  ``ControllerCore.feed``, one block at a time as the live controller node
  takes them (mean); live_other_block_us: the other chains' blocks.
  live_core_share_pct: the live controller's CPU time per second of
  samples, every chain included (target <= 25 % of a core, as the live
  loop benchmark's process figure).
"""

from __future__ import annotations

import gc
import sys
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import parse, report

import processing.controller.batch as core_mod
import schemas
from fieldsim import FieldSpec, SimSpec
from logger.offline import verify as verify_mod
from logger.offline.simfile import simulated_messages
from processing.blocks import ChainBlock
from processing.config import load_preset
from processing.controller import ControllerCore
from schemas.codec import decode_values


def blocks(seconds: float) -> list[ChainBlock]:
    """The chain blocks of a simulated session, decoded as the controller node decodes them."""
    out = []
    cfg = load_preset("mf8480")
    for m in simulated_messages(cfg, SimSpec(seed=1, field=FieldSpec(passes=4)), seconds, "mf8480"):
        parts = m.key.split("/")
        if parts[-1] == "data" and parts[2] in schemas.CHAIN_TYPES:
            chain = parts[2]
            out.append(decode_values(chain, m.payload))
    return out


class _Timed:
    """Wraps a model function: time spent inside it, and the samples it was given."""

    def __init__(self, fn: Any, samples: Any) -> None:
        self.fn, self.samples_of = fn, samples
        self.s = 0.0
        self.calls = 0

    def __call__(self, *a: Any) -> Any:
        t = time.perf_counter()
        r = self.fn(*a)
        self.s += time.perf_counter() - t
        self.calls += 1
        return r


def model_rate(stream: list[ChainBlock], pots_samples: int, live: bool = False) -> tuple[float, float, int]:
    """(model chain samples/s, controller samples/s, model calls) on the verify
    path, or (``live``) fed one block at a time as the live node feeds it."""
    cfg = load_preset("mf8480")
    di = _Timed(core_mod.depth_inputs, None)
    ev = _Timed(core_mod.evaluate, None)
    saved = core_mod.depth_inputs, core_mod.evaluate
    core_mod.depth_inputs, core_mod.evaluate = di, ev  # type: ignore[assignment]
    try:
        core = ControllerCore(cfg, "mf8480")
        t = time.perf_counter()
        if live:
            for b in stream:
                core.feed(b)
        else:
            verify_mod.feed(core, stream)
        wall = time.perf_counter() - t
    finally:
        core_mod.depth_inputs, core_mod.evaluate = saved
    return pots_samples / (di.s + ev.s), pots_samples / wall, di.calls + ev.calls


def live_costs(stream: list[ChainBlock]) -> tuple[float, float, float]:
    """(us per pots block, us per other block, total s) feeding one block at a time."""
    cfg = load_preset("mf8480")
    core = ControllerCore(cfg, "mf8480")
    pots = other = 0.0
    n_pots = n_other = 0
    for b in stream:
        t = time.perf_counter()
        core.feed(b)
        dt = time.perf_counter() - t
        if b.chain == "pots":
            pots += dt
            n_pots += 1
        else:
            other += dt
            n_other += 1
    return pots / n_pots * 1e6, other / n_other * 1e6, pots + other


def step_costs(stream: list[ChainBlock], law: str, clock: Any = time.thread_time) -> tuple[float, float, float, float]:
    """(p50, p99 of one control step's own cost, p50, p99 of a potentiometer
    block's command latency), us, under ``law``, fed one block at a time as
    the live node feeds it. The step: from the start of
    ``ControllerCore._step`` to its command (the estimator and preview of
    ``tracking``, the law); the latency: from ``feed`` of a 10-sample
    potentiometer block to its command (``on_command``, which the node
    publishes first: the fault checks, the models and the smoothing windows
    before the step as well). The derived state and the advice come after the
    command and are in live_block_us. ``clock``: the thread's own CPU time by
    default (what the step costs, without the time other processes on a
    shared machine take the core away), ``time.perf_counter`` for wall time."""
    from dataclasses import replace

    cfg = load_preset("mf8480")
    cfg = replace(cfg, control=replace(cfg.control, law=law))  # type: ignore[arg-type]
    core = ControllerCore(cfg, "mf8480")
    steps: list[float] = []
    blocks: list[float] = []
    orig_step = core._step
    t_feed = [0.0]
    t_step = [0.0]

    def step(*a: Any) -> Any:
        t_step[0] = clock()
        return orig_step(*a)

    def on_command(_c: Any) -> None:
        t = clock()
        steps.append((t - t_step[0]) * 1e6)
        blocks.append((t - t_feed[0]) * 1e6)

    core._step = step  # type: ignore[method-assign]
    core.on_command = on_command
    # the session's blocks held in memory are not the live node's heap: a full collection over them
    # would be timed as a step
    gc.collect()
    gc.freeze()
    try:
        for b in stream:
            t_feed[0] = clock()
            core.feed(b)
    finally:
        gc.unfreeze()

    def q(a: list[float], p: float) -> float:
        a = sorted(a)
        return a[min(len(a) - 1, int(p * len(a)))]

    return q(steps, 0.5), q(steps, 0.99), q(blocks, 0.5), q(blocks, 0.99)


def main() -> None:
    args = parse(__doc__ or "")
    seconds = 20.0 if args.quick else 120.0
    stream = blocks(seconds)
    pots_samples = sum(b.n for b in stream if b.chain == "pots")
    span_s = pots_samples / 1000.0
    rates = [model_rate(stream, pots_samples) for _ in range(2)]
    chain = max(r[0] for r in rates)
    ctl = max(r[1] for r in rates)
    chain_live = model_rate(stream, pots_samples, live=True)[0]
    live = [live_costs(stream) for _ in range(2)]
    pots_us = min(x[0] for x in live)
    other_us = min(x[1] for x in live)
    share = 100.0 * min(x[2] for x in live) / span_s
    steps = {law: min((step_costs(stream, law) for _ in range(2)), key=lambda x: x[3]) for law in ("tracking", "study")}
    wall = {law: min((step_costs(stream, law, time.perf_counter) for _ in range(2)), key=lambda x: x[3])
            for law in ("tracking", "study")}
    p99, block99 = steps["tracking"][1], steps["tracking"][3]
    rows = [
        ("session_simulated_s", span_s, "", ""),
        ("step_tracking_p50_us", steps["tracking"][0], "", ""),
        ("step_tracking_p99_us", p99, "<= 1000", "PASS" if p99 <= 1000 else "MISS"),
        ("step_study_p50_us", steps["study"][0], "", ""),
        ("step_study_p99_us", steps["study"][1], "", ""),
        ("block_tracking_p50_us", steps["tracking"][2], "", ""),
        ("block_tracking_p99_us", block99, "<= 1000", "PASS" if block99 <= 1000 else "MISS"),
        ("block_study_p50_us", steps["study"][2], "", ""),
        ("block_study_p99_us", steps["study"][3], "", ""),
        ("wall_step_tracking_p99_us", wall["tracking"][1], "", ""),
        ("wall_block_tracking_p99_us", wall["tracking"][3], "", ""),
        ("wall_block_study_p99_us", wall["study"][3], "", ""),
        ("chain_msamples_per_s", chain / 1e6, ">= 5", "PASS" if chain >= 5e6 else "MISS"),
        ("chain_model_calls", float(rates[0][2]), "", ""),
        ("chain_live_msamples_per_s", chain_live / 1e6, "", ""),
        ("controller_msamples_per_s", ctl / 1e6, "", ""),
        ("controller_x_real_time", ctl / 1000.0, "", ""),
        ("live_block_us", pots_us, "", ""),
        ("live_other_block_us", other_us, "", ""),
        ("live_core_share_pct", share, "<= 25", "PASS" if share <= 25 else "MISS"),
    ]
    report(f"tlog models on the controller's path ({span_s:.0f} s of samples)", rows, args.json)


if __name__ == "__main__":
    main()
