"""The depth estimator of the tracking law: a Kalman filter of the tine's
depth (mm), with the predicted IID's bias, the tine's compliance under
draught (mm of depth per kN of lower-link pin force) and its lag behind the
tractor's climb (s), fitted beside a trusted depth wheel; stepped once per
control step (10 ms).

- Prediction: the depth moves with the linkage's own movement, IID(alpha)
  (the potentiometer: precise); everything else (the ground under the tine,
  the soil) is a random walk of ``q_depth_mm2_s``.
- The predicted depth IID (IID(alpha) corrected for pitch and sinkage from the
  axle heights) measures depth + compliance x pin force - lag x climb rate:
  the tine rides shallower than the rigid geometry under draught (the study's
  IID reads about 27 mm deeper than its depth wheel at 400 mm, with about
  63 kN on the pins: ``[implement] pin_compliance_mm_kn``), and a tine deep in
  the soil follows the tractor body's rise and fall late, so that climbing
  it works deeper than IID says (lag x the climb rate from GNSS altitude,
  :mod:`processing.controller.climb`). Its noise is the axle-height arms and
  bounce.
- The depth wheel (corrected for pitch) measures depth. It is tested against
  the filter's own uncertainty (the innovation against ``gate_sigma``
  standard deviations of it) and only then used: a reading outside the gate
  is not a measurement of the tine's depth (lifted wheel, broken arm).
  ``trip_steps`` rejections in a row make it implausible (a fault).
- Without a depth wheel (the commercial configuration) the filter runs on IID
  and the last compliance and lag learnt (a recording starts from the ones
  stored beside a trusted wheel, :class:`Learnt`), which it no longer learns
  (nothing observes them), and says so (``no_depth_wheel``).

Pure Python floats on purpose: one step is a few dozen operations, and the
same inputs give the same bits (``tlog verify``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from processing.config import Config


#: a pass teaches the compliance only after this long beside a trusted wheel (s): shorter, and the
#: estimate is mostly the prior it started from
LEARNT_MIN_S = 20.0


@dataclass(frozen=True)
class EstimatorParams:
    """The filter's noise model (per control step unless named per second)."""

    #: the true depth's random walk beside the linkage's movement: ground and soil (mm^2/s)
    q_depth_mm2_s: float = 400.0
    #: IID less the depth wheel's error over one step, as the compliance's fit weighs it (mm^2): its bounce and
    #: the arms (about 35 mm) are slow, so one step counts as a thirtieth of an independent reading
    r_learn_mm2: float = 35.0**2 * 30.0
    #: the fit forgets over this long in work beside a trusted wheel (s): the soil changes
    memory_s: float = 3600.0
    #: the depth wheel's noise over one 10 ms step (mm^2): the wheel on clods, about 4 mm
    r_aid_mm2: float = 25.0
    #: IID's noise over one step (mm^2): the axle-height arms, tyre bounce, the ground the wheel sees
    r_iid_mm2: float = 900.0
    #: where the compliance starts (mm per kN on the pins): configured, or learnt before
    compliance0_mm_kn: float = 0.43
    compliance0_sd_mm_kn: float = 0.2
    #: where the lag behind the climb starts (s): configured, or learnt before (sd 0: no climb term)
    lag0_s: float = 0.0
    lag0_sd_s: float = 0.0
    gate_sigma: float = 6.0
    trip_steps: int = 8

    @classmethod
    def from_config(cls, config: Config) -> EstimatorParams:
        """The configured start: ``[implement] pin_compliance_mm_kn`` (and its sd), ``tine_lag_s`` (and its sd)."""
        i = config.implement
        return cls(compliance0_mm_kn=i.pin_compliance_mm_kn, compliance0_sd_mm_kn=i.pin_compliance_sd_mm_kn,
                   lag0_s=i.tine_lag_s, lag0_sd_s=i.tine_lag_sd_s)  # fmt: skip


@dataclass(frozen=True)
class Learnt:
    """The compliance and lag the estimator holds, and where they come from (the
    ``tine_compliance`` event's and the recording metadata's text).

    ``basis``: "configured" (the configuration's), "stored" (the summary
    database's latest learnt for this tractor and implement) or "learnt"
    (this run, beside a trusted depth wheel, for ``taught_s``)."""

    compliance_mm_kn: float
    compliance_sd_mm_kn: float
    lag_s: float
    lag_sd_s: float
    basis: str
    taught_s: float = 0.0
    t_ns: int = 0

    def text(self) -> str:
        """One line of ``key=value`` (:meth:`parse` reads it back)."""
        return (f"compliance_mm_kn={self.compliance_mm_kn:.6g} compliance_sd_mm_kn={self.compliance_sd_mm_kn:.6g} "
                f"lag_s={self.lag_s:.6g} lag_sd_s={self.lag_sd_s:.6g} basis={self.basis} "
                f"taught_s={self.taught_s:.1f}")  # fmt: skip

    @classmethod
    def parse(cls, text: str, t_ns: int = 0) -> Learnt | None:
        """The state from :meth:`text`; None where the text is not one."""
        try:
            kv = dict(p.split("=", 1) for p in text.split())
            return cls(float(kv["compliance_mm_kn"]), float(kv["compliance_sd_mm_kn"]), float(kv["lag_s"]),
                       float(kv["lag_sd_s"]), kv["basis"], float(kv["taught_s"]), t_ns)  # fmt: skip
        except (KeyError, ValueError):
            return None

    def describe(self) -> str:
        """For the operator: which compliance, from what."""
        how = {"configured": "configured, assumed", "stored": "stored, learnt beside the depth wheel"}.get(
            self.basis, f"learnt beside the depth wheel over {self.taught_s:.0f} s")
        return (f"compliance {self.compliance_mm_kn:.2f} +- {self.compliance_sd_mm_kn:.2f} mm/kN, "
                f"climb lag {self.lag_s:.2f} s ({how})")  # fmt: skip

    def params(self, base: EstimatorParams) -> EstimatorParams:
        """``base`` started from this compliance and lag."""
        return replace(base, compliance0_mm_kn=self.compliance_mm_kn, compliance0_sd_mm_kn=self.compliance_sd_mm_kn,
                       lag0_s=self.lag_s, lag0_sd_s=self.lag_sd_s)  # fmt: skip


@dataclass(slots=True)
class EstimatorState:
    """The filter's depth and its variance; the compliance and lag with their
    information (the inverse covariance, ``l_*``) and information vector (``e_*``)."""

    depth_mm: float = math.nan
    p_dd: float = 0.0
    compliance_mm_kn: float = math.nan
    lag_s: float = 0.0
    p_cc: float = 0.0
    p_cl: float = 0.0
    p_ll: float = 0.0
    l_cc: float = 0.0
    l_cl: float = 0.0
    l_ll: float = 0.0
    e_c: float = 0.0
    e_l: float = 0.0
    iid_prev_mm: float = math.nan
    rejected: int = 0
    taught_steps: int = 0  #: control steps the wheel has taught the compliance since it started


@dataclass(slots=True)
class Estimate:
    """One step's estimate."""

    depth_mm: float
    depth_std_mm: float
    compliance_mm_kn: float
    implausible: bool  #: the depth wheel has been outside the gate ``trip_steps`` steps in a row
    aid_used: bool
    innovation_mm: float  #: depth wheel minus the predicted depth (NaN without a reading)


class DepthEstimator:
    """The filter; ``step`` once per control step.

    The depth is a one-state Kalman filter; IID enters it less its bias, the
    compliance x pin force less the lag x climb rate. The compliance and lag
    are learnt apart from it, by a least-squares fit (in information form,
    from the configured or stored start as its prior) of IID less the trusted
    depth wheel against the pin force and the climb rate: a joint Kalman
    update of the three lets the depth's random walk absorb the slow IID
    error the lag makes, and on the tuning seeds it learnt the lag at half
    what the plain fit finds (0.40 against 0.59 s on seed 101, 0.72 against
    0.86 s on seed 3)."""

    def __init__(self, params: EstimatorParams | None = None, dt_s: float = 0.01) -> None:
        self.p = params or EstimatorParams()
        self.dt_s = dt_s
        self.s = EstimatorState()
        self.basis = "configured"
        self.reset_compliance()

    def reset_compliance(self, compliance_mm_kn: float | None = None) -> None:
        """Start the compliance (and the lag) from the prior, or the compliance from a value learned before."""
        s, p = self.s, self.p
        s.compliance_mm_kn = p.compliance0_mm_kn if compliance_mm_kn is None else compliance_mm_kn
        s.lag_s = p.lag0_s
        s.p_cc, s.p_cl, s.p_ll = p.compliance0_sd_mm_kn**2, 0.0, p.lag0_sd_s**2
        s.l_cc = 1.0 / max(s.p_cc, 1e-12)
        s.l_cl = 0.0
        # a lag of sd 0 is held: no information to add to
        s.l_ll = 1.0 / s.p_ll if s.p_ll > 0.0 else 0.0
        s.e_c, s.e_l = s.l_cc * s.compliance_mm_kn, s.l_ll * s.lag_s
        s.taught_steps = 0

    def learnt(self, t_ns: int = 0) -> Learnt:
        """What the filter holds now: learnt, where the wheel taught it for ``LEARNT_MIN_S``, else its start."""
        s = self.s
        taught = s.taught_steps * self.dt_s
        basis = "learnt" if taught >= LEARNT_MIN_S else self.basis
        return Learnt(s.compliance_mm_kn, math.sqrt(max(s.p_cc, 0.0)), s.lag_s, math.sqrt(max(s.p_ll, 0.0)), basis,
                      taught, t_ns)  # fmt: skip

    def restart(self) -> None:
        """Forget the depth (a new pass, or after a hold); keep the compliance and lag learned."""
        s = self.s
        s.depth_mm, s.p_dd, s.iid_prev_mm, s.rejected = math.nan, 0.0, math.nan, 0

    def step(self, iid_mm: float, iid_pred_mm: float, aid_mm: float, pins_kn: float, learn: bool = True,
             climb_mm_s: float = math.nan) -> Estimate:  # fmt: skip
        """One step: IID(alpha), predicted IID and the corrected depth wheel (mm,
        NaN where absent), the horizontal pin force (kN); ``learn`` lets the
        depth wheel teach the compliance and the lag; ``climb_mm_s`` the
        tractor's rate of climb (NaN: unknown, taken as level). Scalar floats
        throughout (the hot path)."""
        s, p = self.s, self.p
        f = pins_kn if math.isfinite(pins_kn) else 0.0
        # climbing, the tine works deeper than IID says
        # (a lag configured with sd 0 is held: applied, never taught)
        w = climb_mm_s if math.isfinite(climb_mm_s) and (s.l_ll > 0.0 or s.lag_s != 0.0) else 0.0
        bias = s.compliance_mm_kn * f - s.lag_s * w
        if not math.isfinite(s.depth_mm):
            # the first estimate: IID less its bias, with IID's uncertainty, so that a depth wheel
            # wrong from the start (stuck, lifted before the pass) is tested against it like any other
            # reading instead of becoming the estimate; the wheel seeds it only where there is no IID
            if math.isfinite(iid_pred_mm):
                s.depth_mm, s.p_dd = iid_pred_mm - bias, p.r_iid_mm2
            elif math.isfinite(aid_mm):
                s.depth_mm, s.p_dd = aid_mm, p.r_aid_mm2
            else:
                return Estimate(math.nan, math.nan, s.compliance_mm_kn, False, False, math.nan)
            s.iid_prev_mm = iid_mm
        # predict: the depth moves with the linkage
        if math.isfinite(iid_mm):
            if math.isfinite(s.iid_prev_mm):
                s.depth_mm += iid_mm - s.iid_prev_mm
            s.iid_prev_mm = iid_mm
        s.p_dd += p.q_depth_mm2_s * self.dt_s
        # the depth wheel, tested against the prediction first
        used, nu = False, math.nan
        if math.isfinite(aid_mm):
            nu = aid_mm - s.depth_mm
            var = s.p_dd + p.r_aid_mm2
            if nu * nu <= p.gate_sigma * p.gate_sigma * var:
                s.rejected = 0
                used = True
            else:
                s.rejected += 1
        # (no reading: the count stands, so a wheel dropping out between bad readings still trips)
        teach = learn and used and math.isfinite(iid_pred_mm)
        if used:
            self._update(nu, p.r_aid_mm2)
        if teach:
            self._teach(iid_pred_mm - aid_mm, f, w)
            bias = s.compliance_mm_kn * f - s.lag_s * w
        if math.isfinite(iid_pred_mm):
            # IID less its bias: the compliance's and the lag's error is a bias no averaging removes
            self._update(iid_pred_mm - bias - s.depth_mm, p.r_iid_mm2)
        # untaught, the compliance's and the lag's errors are a bias of the depth
        var_d = s.p_dd + (0.0 if teach else f * f * s.p_cc + w * w * s.p_ll - 2.0 * f * w * s.p_cl)
        return Estimate(s.depth_mm, math.sqrt(max(var_d, 0.0)), s.compliance_mm_kn, s.rejected >= p.trip_steps,
                        used, nu)

    def _update(self, nu: float, r: float) -> None:
        """The depth's Kalman update for innovation ``nu`` of a reading with noise ``r``."""
        s = self.s
        k = s.p_dd / (s.p_dd + r)
        s.depth_mm += k * nu
        s.p_dd -= k * s.p_dd

    def _teach(self, y_mm: float, f_kn: float, w_mm_s: float) -> None:
        """One step of the fit y = compliance x f - lag x w (IID less the trusted
        wheel, mm), weighted by ``r_learn_mm2``, forgetting over ``memory_s``."""
        s, p = self.s, self.p
        s.taught_steps += 1
        keep = 1.0 - self.dt_s / p.memory_s
        inv_r = 1.0 / p.r_learn_mm2
        s.l_cc = keep * s.l_cc + f_kn * f_kn * inv_r
        s.e_c = keep * s.e_c + f_kn * y_mm * inv_r
        if s.l_ll <= 0.0:
            # the lag held (none, or configured with sd 0): the compliance alone, the held lag's share taken out
            s.e_c += f_kn * (s.lag_s * w_mm_s) * inv_r
            s.compliance_mm_kn, s.p_cc = s.e_c / s.l_cc, 1.0 / s.l_cc
            return
        x_l = -w_mm_s
        s.l_cl = keep * s.l_cl + f_kn * x_l * inv_r
        s.l_ll = keep * s.l_ll + x_l * x_l * inv_r
        s.e_l = keep * s.e_l + x_l * y_mm * inv_r
        det = s.l_cc * s.l_ll - s.l_cl * s.l_cl
        s.compliance_mm_kn = (s.l_ll * s.e_c - s.l_cl * s.e_l) / det
        s.lag_s = (s.l_cc * s.e_l - s.l_cl * s.e_c) / det
        s.p_cc, s.p_cl, s.p_ll = s.l_ll / det, -s.l_cl / det, s.l_cc / det


def config_with_learnt(config: Config, learnt: Learnt) -> Config:
    """``config`` with its estimator's start (``[implement] pin_compliance_mm_kn``, ``tine_lag_s`` and their
    standard deviations) replaced by ``learnt`` (a recording then carries it, and ``tlog verify`` replays it).
    Each value is held within its key's range, so that the recording's configuration loads again: the fit has
    no bounds of its own (a lag learnt below 0 s starts the next run at 0)."""
    spec = {f.name: f.metadata for f in fields(config.implement)}

    def held(key: str, v: float) -> float:
        lo, hi = spec[key].get("min"), spec[key].get("max")
        return min(max(v, lo if lo is not None else v), hi if hi is not None else v)

    i = replace(config.implement, pin_compliance_mm_kn=held("pin_compliance_mm_kn", learnt.compliance_mm_kn),
                pin_compliance_sd_mm_kn=held("pin_compliance_sd_mm_kn", learnt.compliance_sd_mm_kn),
                tine_lag_s=held("tine_lag_s", learnt.lag_s),
                tine_lag_sd_s=held("tine_lag_sd_s", learnt.lag_sd_s))  # fmt: skip
    return replace(config, implement=i)
