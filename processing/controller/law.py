"""The laws the controller can run (``[control] law``) and their one step.

- ``study``: the published law with its waits (:mod:`processing.control`),
  kept to reproduce the study.
- ``tracking`` (the default): the demand is an absolute depth, the set depth
  (or the work mode's working depth) plus an integral trim of the estimated
  depth's error (:mod:`processing.controller.estimator`), less the pitch and
  sinkage feed-forward (smoothed to what the linkage can follow), plus the
  preview's correction (:mod:`processing.controller.preview`). A moving
  average corrected 70 % at a time random-walks: the study law's excess over
  position control lies below 0.1 Hz, where an integral removes it.
  Anti-windup: the trim stops growing in a direction while the valve or the
  linkage's range is at its limit that way, and it is bounded by
  ``trim_max_mm``. (A test of the demand's lead over the linkage's own
  position, IID(alpha), was tried and dropped: the hitch's steady offset
  between command and position, tens of mm on the refitted simulator, held
  the trim off and left the tine 17 mm deep on the tuning seeds.)

Both hold the last good command on a fault and wait ``settle_s`` after a hold
before they act on the depth again.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from processing._num import polyval
from processing.config import Config
from processing.control import (
    ControlInputs,
    ControlLaw,
    ControlOutput,
    ControlState,
    band_mm,
)
from processing.control import control_step as study_step
from processing.kinematics import iid_slope_mm_deg

#: the working depth's z for the one-sided bands: 1.645 spreads keep 95 % of the distance above the floor
Z_95 = 1.645


@dataclass(frozen=True)
class TrackingLaw:
    """The tracking law's constants."""

    base: ControlLaw
    trim_tau_s: float = 4.0
    trim_max_mm: float = 150.0
    #: the pitch and sinkage feed-forward on top of the trim (off by default: the estimate the trim
    #: corrects already sees the pitch and sinkage, and on the tuning seeds the feed-forward's own
    #: lag made it worse)
    feedforward: bool = False
    #: the spread of the depth around its mean the one-sided modes plan for beside the estimator's (mm), at the
    #: start: from there the spread the law measures (the estimate's around the working depth) over
    #: ``spread_memory_s`` in work, times ``spread_margin``
    spread_mm: float = 15.0
    spread_memory_s: float = 60.0
    #: a spread measured over a minute (some 30 independent stretches at the depth's 2 s correlation) is
    #: itself uncertain by about 1/sqrt(2 x 30), 13 %: the plan takes it 15 % wider
    spread_margin: float = 1.15

    @classmethod
    def from_config(cls, config: Config) -> TrackingLaw:
        c = config.control
        return cls(ControlLaw.from_config(config), c.trim_tau_s, feedforward=c.trim_feedforward,
                   spread_mm=c.depth_spread_mm)


@dataclass(slots=True)
class TrackingState:
    """What the tracking law carries from one step to the next."""

    trim_mm: float = 0.0
    alpha_cmd_deg: float = math.nan
    command_v: float = math.nan
    holding: bool = False
    wait_s: float = 0.0
    #: the squared spread the law has measured (mm^2; NaN: none yet, the configured one stands)
    spread2_mm2: float = math.nan


Law = ControlLaw | TrackingLaw
LawState = ControlState | TrackingState


def make_law(config: Config) -> Law:
    """The configured law."""
    return TrackingLaw.from_config(config) if config.control.law == "tracking" else ControlLaw.from_config(config)


def new_state(law: Law, wait_s: float = 0.0, prev: LawState | None = None) -> LawState:
    """A fresh state (a new pass); the tracking law keeps the spread it measured in ``prev``."""
    if isinstance(law, TrackingLaw):
        spread2 = prev.spread2_mm2 if isinstance(prev, TrackingState) else math.nan
        return TrackingState(wait_s=wait_s, spread2_mm2=spread2)
    return ControlState(wait_s=wait_s)


def settle_s(law: Law) -> float:
    return law.base.settle_s if isinstance(law, TrackingLaw) else law.settle_s


def planned_spread_mm(law: TrackingLaw, spread2_mm2: float) -> float:
    """The spread around the mean the one-sided modes plan for (mm): the one
    the law measured (from the configured one, over ``spread_memory_s``),
    ``spread_margin`` wider; the configured one before it measured any."""
    if math.isfinite(spread2_mm2):
        return law.spread_margin * math.sqrt(spread2_mm2)
    return law.spread_mm


def working_depth_mm(law: TrackingLaw, work_mode: str, set_depth_mm: float, depth_std_mm: float,
                     spread2_mm2: float = math.nan) -> float:  # fmt: skip
    """Where the tracking law aims (mm). Depth mode: the set depth. Fuel and
    work-rate modes: the band's floor plus Z_95 times the depth's spread (the
    spread around the mean the law holds, :func:`planned_spread_mm`, and the
    estimator's own uncertainty, independent), never deeper than the set
    depth: 95 % of the distance no shallower than the floor with the least
    margin."""
    lo, hi = band_mm(work_mode, set_depth_mm)
    if work_mode == "depth":
        return set_depth_mm
    spread = planned_spread_mm(law, spread2_mm2)
    sd = depth_std_mm if math.isfinite(depth_std_mm) else spread
    return min(hi, lo + Z_95 * math.hypot(spread, sd))


def control_step(law: Law, state: LawState, inp: ControlInputs) -> tuple[ControlOutput, LawState]:
    """One step of the configured law: (output, new state)."""
    if isinstance(law, TrackingLaw):
        assert isinstance(state, TrackingState)
        return tracking_step(law, state, inp)
    assert isinstance(state, ControlState)
    return study_step(law, state, inp)


def tracking_step(law: TrackingLaw, state: TrackingState, inp: ControlInputs) -> tuple[ControlOutput, TrackingState]:
    """One step of the tracking law. Never reads a flagged input."""
    b = law.base
    lo, hi = band_mm(inp.work_mode, inp.set_depth_mm)
    alpha_set, v_set = b.set_point_v(inp.set_depth_mm)
    acting = inp.enabled and inp.lowered
    ff = inp.feedforward_mm if law.feedforward else 0.0
    bad = inp.fault or not math.isfinite(inp.depth_mm) or not math.isfinite(ff) or not math.isfinite(inp.preview_mm)
    if bad:
        held = state.command_v if math.isfinite(state.command_v) else b.clamp(v_set)
        out = ControlOutput(held, acting, True, False, lo, hi)
        return out, TrackingState(state.trim_mm, state.alpha_cmd_deg, held, True, state.wait_s, state.spread2_mm2)
    slope = iid_slope_mm_deg(b.fit)
    wait = max(state.wait_s - inp.dt_s, 0.0)
    if state.holding:
        wait = max(wait, b.settle_s)  # the linkage may have moved while the law held
    trim = state.trim_mm
    spread2 = state.spread2_mm2
    correcting = False
    prev_alpha = state.alpha_cmd_deg
    if acting and wait <= 0.0:
        target = working_depth_mm(law, inp.work_mode, inp.set_depth_mm, inp.depth_std_mm, spread2)
        err = target - inp.depth_mm  # positive: too shallow, lower (deeper is +alpha)
        # the spread the law achieves: the estimate around where it aims (the trim holds the mean there)
        k = inp.dt_s / law.spread_memory_s
        prior2 = spread2 if math.isfinite(spread2) else law.spread_mm * law.spread_mm
        spread2 = prior2 + k * (err * err - prior2)
        # anti-windup: no growth toward a limit the valve or the linkage's range already stands at
        at_hi = math.isfinite(state.command_v) and (state.command_v >= b.v_max or prev_alpha >= b.fit.alpha_max_deg)
        at_lo = math.isfinite(state.command_v) and (state.command_v <= b.v_min or prev_alpha <= b.fit.alpha_min_deg)
        if not ((err > 0.0 and at_hi) or (err < 0.0 and at_lo)):
            trim += err * inp.dt_s / law.trim_tau_s
            trim = min(max(trim, -law.trim_max_mm), law.trim_max_mm)
        correcting = True
    offset = trim + ((inp.preview_mm - ff) if acting else 0.0)
    alpha = min(max(alpha_set + offset / slope, b.fit.alpha_min_deg), b.fit.alpha_max_deg)
    # the voltage is a position command: the angle's, absolutely, through the calibration the set point is made
    # with. (Summing each step's change through its direction's calibration, as the study law does, lets the
    # voltage drift from the angle by the two calibrations' difference over every reversal: 1/16 of each
    # lowering-and-raising deeper with this preset's slopes, which the trim then had to chase.)
    v = b.clamp(polyval(b.lower_v, alpha))
    out = ControlOutput(v, acting, False, correcting, lo, hi)
    return out, TrackingState(trim, alpha, v, False, wait, spread2)
