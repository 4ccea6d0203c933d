"""The live loop's nodes on Zenoh: a publisher per sensor chain and the
controller (the valve side, with its watchdog, is ``logger.runtime.valve``;
re-exported here). Each takes a session, so they can
share one process or run as their own processes on their own sessions."""

from __future__ import annotations

import contextlib
import logging
import threading
from collections import Counter, deque
from collections.abc import Callable
from typing import Any

import zenoh

import schemas
from logger.runtime import bus
from logger.runtime.sources import Source
from logger.runtime.valve import ValveNode
from processing.blocks import ChainBlock, ChainCalibrator, RawBlock
from processing.config import Config
from processing.controller import CommandOut, ControllerCore, EventOut, Outputs
from processing.isobus_inputs import GROUPS as ISOBUS_GROUPS
from processing.isobus_inputs import IsobusInputs, signals_of
from processing.rolling import feed_calibrated, with_radius_tracker
from schemas import pb
from schemas.codec import (
    command_to_msg,
    decode_values,
    derived_to_msg,
    encode_block,
    engine_signals,
    event_to_msg,
)

__all__ = ["ChainPublisher", "ControlRequests", "ControllerNode", "SensorNode", "ValveNode", "put_request"]

log = logging.getLogger("tlog")
#: events a controller node keeps for its owner (the newest; every one is published and counted)
EVENTS_KEPT = 256


class ChainPublisher:
    """Calibrates one chain's raw blocks, checks them and publishes them."""

    def __init__(self, session: zenoh.Session, config: Config, tractor: str, chain: str, source: str) -> None:
        self.chain = chain
        self.tractor = tractor
        self.key = bus.chain_key(tractor, chain)
        self.cal = ChainCalibrator(config, chain, tractor, source) if chain != "gnss" else None
        self.source = source
        self.pub = bus.sensor_publisher(session, self.key)
        self.seq = 0
        self.messages = 0
        self.samples = 0
        self.flagged = 0
        self.on_block: Callable[[ChainBlock], None] | None = None
        self._ready: dict[int, ChainBlock] = {}  #: blocks calibrated ahead, by their raw block's id

    def prepare(self, raws: list[RawBlock]) -> None:
        """Calibrate blocks to come, together (``ChainCalibrator.calibrate_many``:
        the same blocks as one at a time); each is published when its raw block is."""
        if self.cal is not None and raws:
            for raw, block in zip(raws, self.cal.calibrate_many(raws), strict=True):
                self._ready[id(raw)] = block

    def publish(self, raw: RawBlock) -> ChainBlock:
        ready = self._ready.pop(id(raw), None) if self._ready else None
        if ready is not None:
            block = ready
        elif self.cal is not None:
            block = self.cal.calibrate(raw.t0_ns, raw.counts, raw.supply_v, raw.excitation_v)
        else:
            block = ChainBlock("gnss", self.seq, raw.t0_ns, raw.period_ns, 1, self.source, self.tractor, gnss=raw.gnss)
            self.seq += 1
        self.pub.put(encode_block(block))
        self.messages += 1
        self.samples += block.n
        if block.flagged is not False:
            self.flagged += sum(int((c.flags != 0).sum()) for c in block.channels.values())
        if self.on_block is not None:
            self.on_block(block)
        return block

    def close(self) -> None:
        if self.pub is not None:
            self.pub.undeclare()
            self.pub = None  # type: ignore[assignment]


class SensorNode:
    """A source and one publisher per chain, in a thread of its own."""

    def __init__(self, session: zenoh.Session, source: Source, config: Config, tractor: str) -> None:
        self.source = source
        self.session = session
        self.tractor = tractor
        self.publishers = {
            c: ChainPublisher(session, config, tractor, c, getattr(source, "name", "") or "source")
            for c in source.chains
        }
        self.extra: dict[str, zenoh.Publisher] = {}
        self.extra_count = Counter[str]()
        self.stop = threading.Event()
        self.error: BaseException | None = None
        self.finished = threading.Event()
        self.unknown_chain = Counter[str]()
        self._thread = threading.Thread(target=self._run, name="tlog-sensors", daemon=True)

    def start(self) -> SensorNode:
        self._thread.start()
        return self

    def _run(self) -> None:
        try:
            while not self.stop.is_set():
                try:
                    blocks = self.source.read(timeout_s=0.2)
                except EOFError:
                    break
                ahead = self.source.lookahead() if hasattr(self.source, "lookahead") else []
                if ahead:  # a source that knows its next blocks (the simulated tractor): calibrated together
                    by_chain: dict[str, list[RawBlock]] = {}
                    for raw in ahead:
                        by_chain.setdefault(raw.chain, []).append(raw)
                    for chain, raws in by_chain.items():
                        if chain in self.publishers:
                            self.publishers[chain].prepare(raws)
                for raw in blocks:
                    p = self.publishers.get(raw.chain)
                    if p is None:
                        self.unknown_chain[raw.chain] += 1
                        continue
                    p.publish(raw)
                for sub, _type, payload in self.source.messages():
                    pub = self.extra.get(sub)
                    if pub is None:
                        chain = sub.split("/")[0]
                        own = self.publishers.get(chain) if sub == f"{chain}/{bus.CHAIN_DATA}" else None
                        # a chain the source makes ready-calibrated (CAN) goes out on the chain's own publisher
                        pub = self.extra[sub] = (
                            own.pub
                            if own is not None
                            else bus.data_publisher(self.session, f"tlog/{self.tractor}/{sub}")
                        )
                    pub.put(payload)
                    self.extra_count[sub] += 1
        except BaseException as exc:  # reported by the owner, never lost
            self.error = exc
            log.exception("sensor node stopped")
        finally:
            self.finished.set()

    def join(self, timeout: float | None = None) -> None:
        self._thread.join(timeout)

    def close(self) -> None:
        if self.stop.is_set() and not self._thread.is_alive():
            return
        self.stop.set()
        if getattr(self.source, "stop", None) is not None:
            self.source.stop.set()  # type: ignore[attr-defined]
        self._thread.join(5)
        for p in self.publishers.values():
            p.close()
        own = {id(p.pub) for p in self.publishers.values()}
        for x in self.extra.values():
            if id(x) not in own:
                x.undeclare()
        self.extra = {}


class ControllerNode:
    """Subscribes to the chains, runs the controller core, publishes the valve
    command, derived state and events. A malformed payload is counted, reported
    as an event and changes nothing.

    One subscription for every key, taken in delivery order, the order a
    recorder sees, so that ``tlog verify`` can feed a recording the same way.
    (Plain Python callbacks are dispatched to several threads: the order of
    two chains' blocks was then a race.) By default each sample is taken in
    the thread that delivers it (``indirect=False``: the publisher's, for a
    local put; the link's, for a remote one), one block at a time: the
    shortest path from a sensor block to its valve command. With ``runs`` the
    samples go into one FIFO that a thread of the node's own drains, whatever
    has arrived taken as one run (``feed_many``: the same outputs as one block
    at a time), cheaper per block the further it has fallen behind, so it
    catches up: the simulated tractor recording faster than real time uses it.
    Each valve command is published the moment it is made."""

    #: samples taken from the FIFO at a time, at most
    MAX_RUN = 512

    def __init__(
        self, session: zenoh.Session, config: Config, tractor: str, runs: bool = False, capacity: int = 4096
    ) -> None:
        self.core = with_radius_tracker(ControllerCore(config, tractor))
        self.core.on_command = self._send_command
        self.tractor = tractor
        self.valve_pub = bus.control_publisher(session, bus.valve_key(tractor))
        self.derived_pub = bus.data_publisher(session, bus.derived_key(tractor))
        self.event_pub = bus.data_publisher(session, bus.event_key(tractor, "controller"))
        self.rejected = Counter[str]()
        self.seq = Counter[str]()
        #: the newest events (``EVENTS_KEPT``), the fault_raised ones apart, and how many of each kind in all
        self.events: deque[EventOut] = deque(maxlen=EVENTS_KEPT)
        self.faults_raised: deque[EventOut] = deque(maxlen=EVENTS_KEPT)
        self.event_counts = Counter[str]()
        self.last_derived: pb.DerivedState | None = None
        #: runs taken and the longest (how far behind the controller fell)
        self.runs = 0
        self.longest_run = 0
        self._lock = threading.Lock()
        self._closed = False
        self._chain_of = {bus.chain_key(tractor, c): c for c in schemas.CHAIN_TYPES}
        self._request_key = bus.request_key(tractor)
        self._engine_key = f"tlog/{tractor}/can/EEC1"  # the CAN source's decoded J1939 group
        #: the isobus profile: the tractor's hitch status and speeds make the core's linkage blocks
        self.isobus = IsobusInputs(config, tractor) if self.core.isobus else None
        self._isobus_keys = {f"tlog/{tractor}/can/{g}": g for g in ISOBUS_GROUPS} if self.isobus else {}
        self._thread: threading.Thread | None = None
        #: called once a sample (or a run) is through and its outputs are out (the node process's collector)
        self.after_sample: Callable[[], None] | None = None
        self._subs: list[Any]
        if runs:
            # one FIFO for every key (the order across keys is the FIFO's); its own outputs in it are skipped
            sub = session.declare_subscriber(bus.all_keys(tractor), zenoh.handlers.FifoChannel(capacity))
            self._subs = [sub]
            self._fifo = sub.handler
            self._thread = threading.Thread(target=self._drain, name="tlog-controller", daemon=True)
            self._thread.start()
        else:
            # the inputs alone: a subscriber on all of the tractor's keys would have every valve command, derived
            # state and event this node puts delivered back to it inside the put, on the way to the valve. Each
            # sample still comes in the delivering thread, one after the other whatever its subscriber, in order.
            keys = (bus.chain_data_keys(tractor), self._request_key, self._engine_key, *self._isobus_keys)
            self._subs = [
                session.declare_subscriber(k, zenoh.handlers.Callback(self._on_sample, indirect=False)) for k in keys
            ]

    def _on_sample(self, sample: zenoh.Sample) -> None:
        try:
            self._take([sample])
        except Exception:  # never lose the controller to one bad sample
            log.exception("controller: sample on %s", sample.key_expr)

    def _drain(self) -> None:
        recv, try_recv = self._fifo.recv, self._fifo.try_recv
        while not self._closed:
            try:
                first = recv()
            except Exception:  # closed: the node is closing
                return
            run = [first]
            while len(run) < self.MAX_RUN:
                try:
                    s = try_recv()
                except Exception:
                    break
                if s is None:
                    break
                run.append(s)
            self.runs += 1
            self.longest_run = max(self.longest_run, len(run))
            try:
                self._take(run)
            except Exception:  # never lose the controller to one bad sample
                log.exception("controller: a run of %d samples", len(run))

    def _take(self, samples: list[zenoh.Sample]) -> None:
        """Samples in order: the chains' blocks fed together, a control request or
        an engine message (EEC1) in its place."""
        blocks: list[ChainBlock] = []
        for sample in samples:
            key = str(sample.key_expr)
            chain = self._chain_of.get(key)
            if chain is not None:
                try:
                    blocks.append(self._decode(chain, sample.payload.to_bytes()))
                except schemas.DecodeError as exc:
                    self._feed(blocks)
                    blocks = []
                    self._reject(key, str(exc))
            elif key == self._request_key:
                self._feed(blocks)
                blocks = []
                self._on_request(sample)
            elif key == self._engine_key:
                self._feed(blocks)
                blocks = []
                self.engine(sample.payload.to_bytes(), key)
            elif key in self._isobus_keys and self.isobus is not None:
                try:
                    m = schemas.decode(pb.J1939Message, sample.payload.to_bytes())
                except schemas.DecodeError as exc:
                    self._feed(blocks)
                    blocks = []
                    self._reject(key, str(exc))
                    continue
                b = self.isobus.take(self._isobus_keys[key], m.t_ns, signals_of(m))
                if b is not None:
                    blocks.append(b)
        self._feed(blocks)
        if self.after_sample is not None:
            self.after_sample()

    @staticmethod
    def _decode(chain: str, payload: bytes) -> ChainBlock:
        return decode_values(chain, payload)

    def _feed(self, blocks: list[ChainBlock]) -> None:
        if not blocks or self._closed:
            return
        with self._lock:
            for out in feed_calibrated(self.core, blocks):
                self._publish(out)

    def engine(self, payload: bytes, key: str = "") -> Outputs:
        """J1939 EEC1 (engine speed, actual percent torque) into the core: PDE
        from the engine's own power. A flagged signal is not used."""
        try:
            m = schemas.decode(pb.J1939Message, payload)
        except schemas.DecodeError as exc:
            return self._reject(key or self._engine_key, str(exc))
        with self._lock:
            self.core.engine(*engine_signals(m))
        return Outputs()

    def handle(self, chain: str, payload: bytes, key: str = "") -> Outputs:
        """Decode and feed one chain payload; publish what it produced."""
        if self._closed:
            return Outputs()
        try:
            block = self._decode(chain, payload)
        except schemas.DecodeError as exc:
            return self._reject(key or bus.chain_key(self.tractor, chain), str(exc))
        with self._lock:
            out = Outputs()
            for o in feed_calibrated(self.core, [block]):
                out.extend(o)
            self._publish(out)
        return out

    def _reject(self, key: str, why: str) -> Outputs:
        with self._lock:
            self.rejected[key] += 1
            ev = EventOut(
                self.core.last_command.t_ns if self.core.last_command else 0, "rejected_input", channel=key, text=why
            )
            out = Outputs(events=[ev])
            self._publish(out)
        log.warning("rejected payload on %s: %s", key, why)
        return out

    def _on_request(self, sample: zenoh.Sample) -> None:
        key = str(sample.key_expr)
        try:
            req = schemas.decode(pb.ControlRequest, sample.payload.to_bytes())
        except schemas.DecodeError as exc:
            self._reject(key, str(exc))
            return
        with self._lock:
            t = self.core.last_command.t_ns if self.core.last_command else 0
            evs = self.core.request(
                t,
                req.work_mode if req.HasField("work_mode") else None,
                req.set_depth_mm if req.HasField("set_depth_mm") else None,
                req.enabled if req.HasField("enabled") else None,
                req.origin,
            )
            self._publish(Outputs(events=evs))

    def _send_command(self, c: CommandOut) -> None:
        """Publish a valve command the moment the law makes it."""
        if self._closed:
            return
        self.valve_pub.put(schemas.encode(command_to_msg(c, self.tractor, self.seq["valve"])))
        self.seq["valve"] += 1

    def _publish(self, out: Outputs) -> None:
        if self._closed:
            return
        for d in out.derived:
            m = derived_to_msg(d, self.tractor, self.seq["derived"])
            self.derived_pub.put(schemas.encode(m))
            self.seq["derived"] += 1
            self.last_derived = m
        for e in out.events:
            self.event_pub.put(schemas.encode(event_to_msg(e, self.tractor, self.seq["event"])))
            self.seq["event"] += 1
            self.events.append(e)
            self.event_counts[e.kind] += 1
            if e.kind == "fault_raised":
                self.faults_raised.append(e)

    def close(self) -> None:
        if self._closed:
            return
        for sub in self._subs:
            with contextlib.suppress(Exception):  # the session may be closed already
                sub.undeclare()
        if self._thread is not None:
            self._thread.join(5)  # what was queued is taken first
        with self._lock:
            self._closed = True
            for p in (self.valve_pub, self.derived_pub, self.event_pub):
                p.undeclare()


class ControlRequests:
    """Sends control requests to a tractor's controller on a publisher of
    their own (reliable, blocking, interactive high: :func:`bus.request_publisher`)."""

    def __init__(self, session: zenoh.Session, tractor: str) -> None:
        self.pub = bus.request_publisher(session, bus.request_key(tractor))
        self.sent = 0

    def put(self, **fields: Any) -> None:
        """Ask the controller to change work mode, set depth or on/off."""
        self.pub.put(schemas.encode(pb.ControlRequest(**fields)))
        self.sent += 1

    def close(self) -> None:
        with contextlib.suppress(Exception):  # the session may be closed already
            self.pub.undeclare()


def put_request(session: zenoh.Session, tractor: str, **fields: Any) -> None:
    """One control request (a publisher declared for it; hold a
    :class:`ControlRequests` to send many)."""
    req = ControlRequests(session, tractor)
    try:
        req.put(**fields)
    finally:
        req.close()
