"""The simulated tractor as a source: every chain, paced by a clock.

The simulator runs ahead in chunks (``CHUNK_MS`` of simulated time, shorter
than the hydraulics' shortest dead time) and its blocks are delivered tick by
tick (one potentiometer block period, 10 ms), each when its time is due.
tlog's valve commands act at their own sample time: a command's effect comes
a dead time later, beyond the chunk being delivered, so it is in time for the
chunk it acts in when the controller has answered the blocks before; the
source waits for that (at most ``COMMAND_WAIT_S``) before it runs the next
chunk. Given its seed the simulated tractor is then deterministic, however
fast or slow the machine: what ``logger.offline.simfile`` records offline.
"""

from __future__ import annotations

import dataclasses
import threading
import time
from collections import deque
from typing import Any

import numpy as np

from fieldsim import SimSpec
from fieldsim.ecu import EcuSpec, TractorEcu
from fieldsim.rig import SimRig, Tick
from fieldsim.truth import Truth
from logger.runtime.clock import Clock, WallClock
from logger.runtime.sources import Source
from processing.blocks import RawBlock
from processing.config import Config
from trials.compare import RunStats

CHUNK_MS = 250  #: simulated time per simulator run (below the 388 ms lowering dead time)
COMMAND_WAIT_S = 1.0  #: wall time the source waits for the controller's commands before going on without
BEHIND_S = 0.5  #: this far behind its schedule (wall) the source stops trying to catch up
#: ticks due this soon after a wake-up (wall) are delivered with it: a fast simulated tractor wakes
#: once for a few ticks, not once a tick (each wake-up and each lone put costs the node CPU)
WAKE_S = 0.002


def sim_chunk(config: Config, spec: SimSpec) -> int:
    """1 kHz samples per simulator run: ``CHUNK_MS``, a whole number of ticks,
    at least 50 ms shorter than the shortest dead time."""
    rig_tick = SimRig.tick_samples(config)
    dead_ms = 1000.0 * min(spec.hydraulics.lower_delay_s, spec.hydraulics.lift_delay_s)
    ms = min(CHUNK_MS, dead_ms - 50.0)
    return max(rig_tick, int(ms // rig_tick) * rig_tick)


class SimSource(Source):
    """Raw blocks from the simulator. ``speed`` scales simulated time against
    the clock (0 = as fast as possible); ``valve_command`` closes the loop."""

    name = "sim"

    def __init__(
        self,
        config: Config,
        spec: SimSpec | None = None,
        speed: float = 1.0,
        clock: Clock | None = None,
        t0_ns: int = 0,
        isobus_interface: str | None = None,
        isobus_channel: str | None = None,
        ecu: EcuSpec | None = None,
        only_chains: tuple[str, ...] | None = None,
        **options: Any,
    ) -> None:
        """``only_chains``: the chains delivered (the isobus profile: ``("gnss",)``, the
        retrofit's sensors absent; the simulator's physics runs whole either way)."""
        super().__init__(config, **options)
        self._only = None if only_chains is None else frozenset(only_chains)
        self.spec = spec or SimSpec()
        self.rig = SimRig(config, self.spec, t0_ns, chunk=sim_chunk(config, self.spec))
        #: the simulated tractor's own ECU on a python-can bus (``isobus_interface``): its frames as ticks are
        #: delivered, its answer to the implement's commands (fieldsim.ecu)
        self.ecu: TractorEcu | None = None
        self.isobus: Any = None
        self._ecu_out: deque[tuple[int, int, bytes]] = deque()
        #: the chunk's truth the ECU broadcasts from, tick by tick as delivered (its timeouts on delivered time)
        self._ecu_truth: Any = None
        self._ecu_k = 0
        if isobus_interface:
            import can

            self.ecu = TractorEcu(ecu or EcuSpec(), self.rig.sim.hitch, self.spec.seed, t0_ns)
            self.isobus = can.Bus(interface=isobus_interface, channel=isobus_channel)
        self.t0_ns = t0_ns
        self.speed = speed
        self.clock = clock or WallClock()
        self._t0_clock = self.clock.now_ns()
        self._wake_until = -1  #: ticks due up to this clock time are delivered without a wait of their own
        self._lock = threading.Lock()
        self._commands = threading.Condition(self._lock)
        self.stats = RunStats("sim", config.control.set_depth_mm, width_m=config.implement.width_m)
        self.stop = threading.Event()
        self.duration_ns: int | None = None
        self._ticks: deque[Tick] = deque()
        self._fresh: list[RawBlock] = []  #: the blocks of the chunk run last, until looked ahead at
        self._t_ns = 0  #: the last delivered tick's end
        self._last_cmd_ns: int | None = None
        self._need_ns: int | None = None  #: the command time a simulator run is waiting to pass, while it waits
        self._handed_back = False  #: the valve side gave the linkage back to the tractor's own control
        self._step_ns = config.chains["pots"].period_ns * config.chains["pots"].block_samples
        self._dead_ns = int(1e9 * min(self.spec.hydraulics.lower_delay_s, self.spec.hydraulics.lift_delay_s))
        #: times the source fell BEHIND_S behind its schedule and gave up catching up
        self.fell_behind = 0
        #: simulator runs that went ahead without the controller's commands (it did not answer in time)
        self.late_commands = 0
        #: the tractor ECU's frames its bus refused
        self.isobus_send_errors = 0
        #: called with the simulated time of each tick as it is delivered
        self.on_tick: Any = None
        #: a simulated depth check (fieldsim.depthprobe.DepthProbe) reading the simulator's depth, or None
        self.probe: Any = None

    def start_clock(self) -> None:
        """Simulated time 0 is now on the clock (pacing starts here)."""
        self._t0_clock = self.clock.now_ns()
        self._wake_until = -1

    def read(self, timeout_s: float | None = None) -> list[RawBlock]:
        if self.duration_ns is not None and self._t_ns >= self.duration_ns:
            raise EOFError("simulated duration reached")
        if not self._ticks:
            if self.rig.finished:
                raise EOFError("simulated field finished")
            self._wait_for_commands()
            with self._lock:
                truth, ticks = self.rig.advance_ticks()
            self.stats.add(truth)
            self.last_truth = truth
            if self.probe is not None:
                self.probe.add(truth, self.t0_ns)
            if self.ecu is not None:
                self._ecu_truth, self._ecu_k = truth, 0
            self._ticks.extend(ticks)
            self._fresh = [b for t in ticks for b in t.blocks]
        tick = self._ticks[0]
        if self.speed > 0:
            due = self._t0_clock + int(tick.t_end_ns / self.speed)
            late = self.clock.now_ns() - due
            if late > BEHIND_S * 1e9:
                # the machine cannot hold the speed: run as fast as it can from here, without a burst to catch up
                self._t0_clock += late
                self.fell_behind += 1
            elif due > self._wake_until:
                if not self.clock.sleep_until_ns(due, self.stop):
                    return []
                self._wake_until = due + int(WAKE_S * 1e9)
        self._ticks.popleft()
        self._t_ns = tick.t_end_ns
        if self.ecu is not None:
            self._isobus(tick.t_end_ns + self.t0_ns)
        if self.on_tick is not None:
            self.on_tick(tick.t_end_ns)
        return tick.blocks if self._only is None else [b for b in tick.blocks if b.chain in self._only]

    @property
    def chains(self) -> list[str]:
        return [c for c in self.config.chains if self._only is None or c in self._only]

    def _isobus(self, upto_ns: int) -> None:
        """The tractor ECU's frames due by ``upto_ns`` onto its bus; what came from the bus into it."""
        import can

        assert self.ecu is not None
        bus = self.isobus
        tr = self._ecu_truth
        if tr is not None:
            end = int(np.searchsorted(tr.t_ns, upto_ns - self.t0_ns, side="right"))
            if end > self._ecu_k:
                a = self._ecu_k
                part = Truth(**{f.name: getattr(tr, f.name)[a:end] for f in dataclasses.fields(Truth)})
                self._ecu_out.extend(self.ecu.frames(part))
                self._ecu_k = end
        msg = bus.recv(0)
        while msg is not None:
            if msg.is_extended_id and not msg.is_error_frame:
                with self._lock:
                    answer = self.ecu.receive(self._t_ns, msg.arbitration_id, bytes(msg.data))
                self._ecu_out.extend(answer)
            msg = bus.recv(0)
        out = self._ecu_out
        while out and out[0][0] <= upto_ns:
            _t, cid, data = out.popleft()
            try:
                bus.send(can.Message(arbitration_id=cid, data=data, is_extended_id=True))
            except can.CanError:
                self.isobus_send_errors += 1

    def close(self) -> None:
        if self.isobus is not None:
            self.isobus.shutdown()
            self.isobus = None

    def lookahead(self) -> list[RawBlock]:
        """Once per simulator run: every block of it, in delivery order, the
        ones not yet delivered included (their publishers calibrate them together)."""
        fresh, self._fresh = self._fresh, []
        return fresh if self._only is None else [b for b in fresh if b.chain in self._only]

    def _wait_for_commands(self) -> None:
        """Before a simulator run: the commands that act within it, those of
        the blocks up to a dead time before its end, have come (when tlog
        drives the hitch and a controller answers at all)."""
        if self.spec.hitch.mode != "tlog" or self._handed_back:
            return  # the valve side handed the linkage back: no command is coming until the operator re-enables
        # the physics is worked out in whole steps: up to the horizon this run reaches
        need = self.rig.sim.horizon_ns(self.rig.chunk) - self._dead_ns - self._step_ns
        deadline = time.monotonic() + COMMAND_WAIT_S
        with self._commands:
            self._need_ns = need
            try:
                while self._last_cmd_ns is not None and self._last_cmd_ns <= need and not self.stop.is_set():
                    left = deadline - time.monotonic()
                    if left <= 0:
                        self.late_commands += 1
                        return
                    self._commands.wait(min(left, 0.05))
            finally:
                self._need_ns = None

    def valve_command(self, volts: float, active: bool, t_ns: int | None = None) -> None:
        """tlog's command made at sample time ``t_ns`` (now in simulated time when not given)."""
        with self._commands:
            t = self._t_ns if t_ns is None else int(t_ns) - self.t0_ns  # a hand-back: now, as delivered
            self.rig.sim.valve_command(t, volts, active)
            if t_ns is None and not active:
                self._handed_back = True  # the valve side's hand-back (a controller's command has its sample time)
            elif active:
                self._handed_back = False
            self._last_cmd_ns = t if self._last_cmd_ns is None else max(self._last_cmd_ns, t)
            if self._need_ns is not None and self._last_cmd_ns > self._need_ns:
                self._commands.notify_all()  # the run waiting for it can go (not woken for each command before)

    def hand_back(self) -> None:
        """The valve side gives the linkage back to the tractor's own hitch control (its watchdog)."""
        self.valve_command(float("nan"), False)

    @property
    def sim_t_ns(self) -> int:
        """Simulated time since this simulator started: the end of the last tick
        delivered (its sample times are ``t0_ns`` later)."""
        return self._t_ns

    @property
    def sample_t_ns(self) -> int:
        """The sample time now."""
        return self._t_ns + self.t0_ns
