"""The study's linkage depth control law (``[control] law = "study"``) as a
pure step, and the work-mode bands. The default law, ``tracking``, is in
:mod:`processing.controller.law`.

The published law: the set depth becomes a lower-link angle (inverse of
IID(alpha)) and that a valve voltage through the lowering calibration; the
correction is taken from the set depth and the measured depth (error = set
depth - AID) and made only while the smoothed depth is outside the work
mode's band, so the law corrects toward the set depth, never toward the
middle of the band; the angle change becomes a voltage correction through the
raising or lowering calibration, by its sign; the command is clamped to the
valve's range. It acts only while enabled and lowered, and on a flagged input
it holds the last good command.

Beyond the published law, and sound for a hydraulic linkage: the hydraulics
answer after 0.39-0.48 s and then move at about 31 mm/s lifting (Appendix
E's step; lowering assumed of the same order), so a correction is made once
(``correction_fraction`` of the error) and the law then waits ``settle_s``
plus the travel time in that direction (``lift_speed_mm_s`` or
``lower_speed_mm_s``) before it judges the depth again. Correcting on every
10 ms value instead integrates the error faster than the linkage can answer,
and makes the loop oscillate.

Also beyond it (DESIGN.md allows it): the pitch- and sinkage-predicted depth
change can be cancelled by feed-forward.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from processing._num import polyval
from processing.config import WORK_MODES, Config
from processing.kinematics import LinkageFit, alpha_for_depth_deg, iid_slope_mm_deg


def band_mm(work_mode: str, set_depth_mm: float) -> tuple[float, float]:
    """The band (shallowest, deepest) in mm inside which no correction is made.

    work-rate: 25 % shallower than set, never deeper; fuel: 20 % shallower,
    never deeper; depth: +-20 mm."""
    if work_mode == "work-rate":
        return (0.75 * set_depth_mm, set_depth_mm)
    if work_mode == "fuel":
        return (0.80 * set_depth_mm, set_depth_mm)
    if work_mode == "depth":
        return (set_depth_mm - 20.0, set_depth_mm + 20.0)
    raise ValueError(f"unknown work mode {work_mode!r} (modes: {', '.join(WORK_MODES)})")


def band_target_mm(work_mode: str, set_depth_mm: float) -> float:
    """Where a correction aims (mm): the set depth, whatever the band."""
    band_mm(work_mode, set_depth_mm)  # an unknown mode is an error here too
    return set_depth_mm


@dataclass(frozen=True)
class ControlLaw:
    """The constants of the law, taken from a configuration."""

    lower_v: tuple[float, ...]
    raise_v: tuple[float, ...]
    v_min: float
    v_max: float
    fit: LinkageFit
    correction_fraction: float
    settle_s: float
    lift_speed_mm_s: float
    lower_speed_mm_s: float
    feedforward: bool

    @classmethod
    def from_config(cls, config: Config) -> ControlLaw:
        v, c = config.valve, config.control
        return cls(
            v.lower_v,
            v.raise_v,
            v.v_min,
            v.v_max,
            config.fit,
            c.correction_fraction,
            c.settle_s,
            c.lift_speed_mm_s,
            c.lower_speed_mm_s,
            c.feedforward,
        )

    def clamp(self, v: float) -> float:
        """Clamp a voltage to the valve's operating range."""
        return min(max(v, self.v_min), self.v_max)

    def travel_s(self, d_alpha_deg: float) -> float:
        """How long the linkage takes to move the implement by an angle change
        (s): lowering (+alpha) and lifting at their own speeds."""
        mm = abs(d_alpha_deg) * iid_slope_mm_deg(self.fit)
        return mm / (self.lower_speed_mm_s if d_alpha_deg > 0.0 else self.lift_speed_mm_s)

    def delta_v(self, alpha_from_deg: float, d_alpha_deg: float) -> float:
        """Voltage change for an angle change: lowering (deeper, +alpha) through
        the lowering calibration, raising through the raising calibration."""
        cal = self.lower_v if d_alpha_deg >= 0.0 else self.raise_v
        return polyval(cal, alpha_from_deg + d_alpha_deg) - polyval(cal, alpha_from_deg)

    def set_point_v(self, set_depth_mm: float) -> tuple[float, float]:
        """(alpha_set_deg, volts) for a set depth, through the lowering calibration."""
        a = alpha_for_depth_deg(set_depth_mm, self.fit)
        return a, polyval(self.lower_v, a)


@dataclass(slots=True)
class ControlState:
    """What the law carries from one step to the next."""

    correction_v: float = 0.0
    correction_deg: float = 0.0
    command_v: float = math.nan
    holding: bool = False
    wait_s: float = 0.0


@dataclass(slots=True, kw_only=True)
class ControlInputs:
    """One step's inputs. ``depth_mm`` is the smoothed depth; ``new_value``
    says whether a new smoothed value arrived since the last step (corrections
    are made only on new values, every ``dt_s``)."""

    depth_mm: float
    set_depth_mm: float
    work_mode: str
    enabled: bool
    lowered: bool
    fault: bool
    new_value: bool = True
    dt_s: float = 0.01
    feedforward_mm: float = 0.0
    #: the tracking law's inputs (the study law reads none of them): the estimator's spread of
    #: ``depth_mm`` (mm), the linkage's own position IID(alpha) (mm) and the preview's correction (mm)
    depth_std_mm: float = math.nan
    linkage_mm: float = math.nan
    preview_mm: float = 0.0


@dataclass(slots=True)
class ControlOutput:
    """The valve command and why."""

    command_v: float
    active: bool
    holding: bool
    correcting: bool
    band_lo_mm: float
    band_hi_mm: float


def control_step(law: ControlLaw, state: ControlState, inp: ControlInputs) -> tuple[ControlOutput, ControlState]:
    """One step of the law: (output, new state). Never reads a flagged input."""
    lo, hi = band_mm(inp.work_mode, inp.set_depth_mm)
    alpha_set, v_set = law.set_point_v(inp.set_depth_mm)
    acting = inp.enabled and inp.lowered
    bad = inp.fault or not math.isfinite(inp.depth_mm) or not math.isfinite(inp.feedforward_mm)
    if bad:
        held = state.command_v if math.isfinite(state.command_v) else law.clamp(v_set + state.correction_v)
        out = ControlOutput(held, acting, True, False, lo, hi)
        return out, ControlState(state.correction_v, state.correction_deg, held, True, state.wait_s)
    corr_v, corr_deg = state.correction_v, state.correction_deg
    wait = max(state.wait_s - inp.dt_s, 0.0) if inp.new_value else state.wait_s
    if state.holding:
        # the linkage may have moved while the law held: wait for it afresh before judging the depth
        wait = max(wait, law.settle_s)
    correcting = False
    if acting and inp.new_value and wait <= 0.0 and not (lo <= inp.depth_mm <= hi):
        slope = iid_slope_mm_deg(law.fit)
        err = inp.set_depth_mm - inp.depth_mm  # positive: too shallow, lower (deeper is +alpha)
        d_alpha = err / slope * law.correction_fraction
        corr_v += law.delta_v(alpha_set + corr_deg, d_alpha)
        corr_deg += d_alpha
        wait = law.settle_s + law.travel_s(d_alpha)
        # anti-windup: the accumulated correction may not push past the valve range
        if v_set + corr_v > law.v_max or v_set + corr_v < law.v_min:
            corr_v = law.clamp(v_set + corr_v) - v_set
        correcting = True
    v = v_set + corr_v
    if acting and law.feedforward and inp.feedforward_mm != 0.0:
        ff_deg = -inp.feedforward_mm / iid_slope_mm_deg(law.fit)
        v += law.delta_v(alpha_set + corr_deg, ff_deg)
    v = law.clamp(v)
    out = ControlOutput(v, acting, False, correcting, lo, hi)
    return out, ControlState(corr_v, corr_deg, v, False, wait)
