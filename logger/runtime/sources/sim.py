"""The simulated tractor as a source: every chain, paced by a clock."""

from __future__ import annotations

import threading
from typing import Any

from logger.runtime.clock import Clock, WallClock
from logger.runtime.sources import Source
from processing.blocks import RawBlock
from processing.compare import RunStats
from processing.config import Config
from processing.simrig import SimRig
from processing.simulator import SimSpec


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
        **options: Any,
    ) -> None:
        super().__init__(config, **options)
        self.spec = spec or SimSpec()
        self.rig = SimRig(config, self.spec, t0_ns)
        self.t0_ns = t0_ns
        self.speed = speed
        self.clock = clock or WallClock()
        self._t0_clock = self.clock.now_ns()
        self._lock = threading.Lock()
        self.stats = RunStats("sim", config.control.set_depth_mm, width_m=config.implement.width_m)
        self.stop = threading.Event()
        self.duration_ns: int | None = None

    def read(self, timeout_s: float | None = None) -> list[RawBlock]:
        if self.rig.finished or (self.duration_ns is not None and self.rig.t_ns >= self.duration_ns):
            raise EOFError("simulated field finished")
        if self.speed > 0:
            due = self._t0_clock + int((self.rig.t_ns + self.rig.chunk * 1_000_000) / self.speed)
            if not self.clock.sleep_until_ns(due, self.stop):
                return []
        with self._lock:
            truth, blocks = self.rig.advance()
        self.stats.add(truth)
        self.last_truth = truth
        return blocks

    def valve_command(self, volts: float, active: bool) -> None:
        """tlog's command, effective now in simulated time."""
        with self._lock:
            self.rig.sim.valve_command(self.rig.t_ns, volts, active)

    def hand_back(self) -> None:
        """The valve side gives the linkage back to the tractor's own hitch control (its watchdog)."""
        self.valve_command(float("nan"), False)

    @property
    def sim_t_ns(self) -> int:
        """Simulated time since this simulator started (its sample times are ``t0_ns`` later)."""
        return self.rig.t_ns

    @property
    def sample_t_ns(self) -> int:
        """The sample time now."""
        return self.rig.t_ns + self.t0_ns
