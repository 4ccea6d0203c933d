"""The controller's outputs (valve commands, derived state, events) and the
constants of its fail-safe."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

IMPLAUSIBLE = 1 << 8
PLAUSIBLE_MM = 100.0
CLEAR_NS = 100_000_000  #: a fault clears 100 ms after its last bad sample (the smoothing window flushes)
STALE_NS = 250_000_000  #: a chain silent this long (beyond its block) is missing
LIFT_RATE_MM_S = 150.0  #: the predicted depth falling faster than this is a lift, not the soil
LAW_CHAINS = ("pins", "links", "pots")


@dataclass(kw_only=True)
class CommandOut:
    """A valve command."""

    t_ns: int
    command_v: float
    active: bool
    holding: bool
    correcting: bool
    depth_mm: float
    set_depth_mm: float
    work_mode: str
    band_lo_mm: float
    band_hi_mm: float
    feedforward_mm: float


@dataclass
class EventOut:
    """Something that happened."""

    t_ns: int
    kind: str  # pass_started, pass_ended, fault_raised, fault_cleared, mode_changed, settings_changed, rejected_input
    channel: str = ""
    flag_bits: int = 0
    work_mode: str = ""
    set_depth_mm: float = math.nan
    enabled: bool = False
    pass_id: int = 0
    text: str = ""


@dataclass
class DerivedOut:
    """The derived state at one instant (means over the last control step)."""

    t_ns: int
    values: dict[str, float]
    active_faults: list[str]
    advice: list[str]
    work_mode: str
    set_depth_mm: float
    enabled: bool
    lowered: bool


@dataclass
class _Fault:
    bits: int = 0
    first_ns: int = 0
    last_bad_ns: int = 0
    seen_ns: int = 0  #: the newest sample time seen on the faulty input (good or bad)


@dataclass
class Outputs:
    """What one block produced."""

    commands: list[CommandOut] = field(default_factory=list)
    derived: list[DerivedOut] = field(default_factory=list)
    events: list[EventOut] = field(default_factory=list)

    def extend(self, other: Outputs) -> None:
        self.commands += other.commands
        self.derived += other.derived
        self.events += other.events
