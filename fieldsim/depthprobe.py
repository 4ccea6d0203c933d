"""A simulated depth check: a technician's probe (or rule) reading of the
tine's depth at a few spots of a pass.

The depth is the simulator's own (``Truth.depth_mm``, from its physics), read
with a probe error: uniform within ``+- error_mm`` (a rule read to the
nearest centimetre, the probe's point in loose soil), drawn from the seed. It
is a measurement, not the truth: each reading differs from the true depth by
up to ``error_mm``."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from fieldsim.truth import Truth


@dataclass
class DepthProbe:
    """Readings at ``spots`` places of each of ``passes`` (pass indices), evenly along
    ``first..last`` of its ``length_m`` (fractions), with the implement lowered and in the ground."""

    length_m: float
    spots: int = 8
    error_mm: float = 10.0
    seed: int = 0
    passes: tuple[int, ...] = (0,)
    first: float = 0.15
    last: float = 0.85
    #: (t_ns, measured depth mm, true depth mm)
    readings: list[tuple[int, float, float]] = field(default_factory=list)
    _next: dict[int, int] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self._along = np.linspace(self.first, self.last, self.spots) * self.length_m
        self._rng = np.random.default_rng([self.seed, 0xDE97])

    def add(self, truth: Truth, t0_ns: int = 0) -> None:
        """Take the readings whose spots this chunk of truth passes (``t0_ns``: the recording's time of sample 0)."""
        for p in self.passes:
            k = self._next.get(p, 0)
            on = (truth.pass_index == p) & truth.lowered_cmd.astype(bool) & (truth.depth_mm > 0)
            while k < self.spots:
                hit = np.flatnonzero(on & (truth.along_m >= self._along[k]))
                if hit.size == 0:
                    break
                i = int(hit[0])
                true = float(truth.depth_mm[i])
                measured = true + float(self._rng.uniform(-self.error_mm, self.error_mm))
                self.readings.append((int(truth.t_ns[i]) + t0_ns, measured, true))
                k += 1
            self._next[p] = k

    @property
    def expected(self) -> int:
        """The readings the check takes when every pass it reads is driven."""
        return self.spots * len(self.passes)

    def csv_text(self) -> str:
        """The readings as a depth check's CSV (``t_ns,depth_mm``, the depth to the nearest mm as read)."""
        rows = [f"# simulated depth check: probe error uniform within +-{self.error_mm:g} mm", "t_ns,depth_mm"]
        rows += [f"{t},{round(d)}" for t, d, _ in self.readings]
        return "\n".join(rows) + "\n"
