"""The depth estimator of the tracking law: a two-state Kalman filter of the
tine's depth (mm) and the tine's compliance under draught (mm of depth per kN
of lower-link pin force), stepped once per control step (10 ms).

- Prediction: the depth moves with the linkage's own movement, IID(alpha)
  (the potentiometer: precise); everything else (the ground under the tine,
  the soil) is a random walk of ``q_depth_mm2_s``.
- The predicted depth IID (IID(alpha) corrected for pitch and sinkage from the
  axle heights) measures depth + compliance x pin force: the tine rides
  shallower than the rigid geometry under draught (the study's IID reads about
  27 mm deeper than its depth wheel at 400 mm, with about 63 kN on the pins:
  ``compliance0_mm_kn``). Its noise is the axle-height arms and bounce.
- The depth wheel (corrected for pitch) measures depth. It is tested against
  the filter's own uncertainty (the innovation against ``gate_sigma``
  standard deviations of it) and only then used: a reading outside the gate
  is not a measurement of the tine's depth (lifted wheel, broken arm).
  ``trip_steps`` rejections in a row make it implausible (a fault).
- Without a depth wheel (the commercial configuration) the filter runs on IID
  and the last compliance estimate, which it no longer learns (nothing
  observes it), and says so (``no_depth_wheel``).

Pure Python floats on purpose: one step is a few dozen operations, and the
same inputs give the same bits (``tlog verify``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class EstimatorParams:
    """The filter's noise model (per control step unless named per second)."""

    #: the true depth's random walk beside the linkage's movement: ground and soil (mm^2/s)
    q_depth_mm2_s: float = 400.0
    #: the compliance's random walk while the wheel teaches it ((mm/kN)^2/s): slow, soil changes
    q_compliance_s: float = 2e-6
    #: the depth wheel's noise over one 10 ms step (mm^2): the wheel on clods, about 4 mm
    r_aid_mm2: float = 25.0
    #: IID's noise over one step (mm^2): the axle-height arms, tyre bounce, the ground the wheel sees
    r_iid_mm2: float = 900.0
    #: the study's IID excess over its depth wheel (27 mm at about 63 kN on the pins), mm per kN
    compliance0_mm_kn: float = 0.43
    compliance0_sd_mm_kn: float = 0.2
    gate_sigma: float = 6.0
    trip_steps: int = 8


@dataclass(slots=True)
class EstimatorState:
    """The filter's state and covariance."""

    depth_mm: float = math.nan
    compliance_mm_kn: float = math.nan
    p_dd: float = 0.0
    p_dc: float = 0.0
    p_cc: float = 0.0
    iid_prev_mm: float = math.nan
    rejected: int = 0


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
    """The filter; ``step`` once per control step."""

    def __init__(self, params: EstimatorParams | None = None, dt_s: float = 0.01) -> None:
        self.p = params or EstimatorParams()
        self.dt_s = dt_s
        self.s = EstimatorState()
        self.reset_compliance()

    def reset_compliance(self, compliance_mm_kn: float | None = None) -> None:
        """Start the compliance from the prior (or a value learned before)."""
        c = self.p.compliance0_mm_kn if compliance_mm_kn is None else compliance_mm_kn
        self.s.compliance_mm_kn = c
        self.s.p_cc = self.p.compliance0_sd_mm_kn**2
        self.s.p_dc = 0.0

    def restart(self) -> None:
        """Forget the depth (a new pass, or after a hold); keep the compliance learned."""
        s = self.s
        s.depth_mm, s.p_dd, s.p_dc, s.iid_prev_mm, s.rejected = math.nan, 0.0, 0.0, math.nan, 0

    def step(self, iid_mm: float, iid_pred_mm: float, aid_mm: float, pins_kn: float, learn: bool = True) -> Estimate:
        """One step: IID(alpha), predicted IID and the corrected depth wheel (mm,
        NaN where absent), the horizontal pin force (kN); ``learn`` lets the
        depth wheel teach the compliance. Scalar floats throughout (the hot path)."""
        s, p = self.s, self.p
        f = pins_kn if math.isfinite(pins_kn) else 0.0
        if not math.isfinite(s.depth_mm):
            # the first estimate: IID less the compliance, with IID's uncertainty, so that a depth wheel
            # wrong from the start (stuck, lifted before the pass) is tested against it like any other
            # reading instead of becoming the estimate; the wheel seeds it only where there is no IID
            if math.isfinite(iid_pred_mm):
                s.depth_mm, s.p_dd = iid_pred_mm - s.compliance_mm_kn * f, p.r_iid_mm2
            elif math.isfinite(aid_mm):
                s.depth_mm, s.p_dd = aid_mm, p.r_aid_mm2
            else:
                return Estimate(math.nan, math.nan, s.compliance_mm_kn, False, False, math.nan)
            s.p_dc = 0.0
            s.iid_prev_mm = iid_mm
        # predict: the depth moves with the linkage
        if math.isfinite(iid_mm):
            if math.isfinite(s.iid_prev_mm):
                s.depth_mm += iid_mm - s.iid_prev_mm
            s.iid_prev_mm = iid_mm
        s.p_dd += p.q_depth_mm2_s * self.dt_s
        has_aid = math.isfinite(aid_mm)
        # the depth wheel, tested against the prediction (and the compliance's part of it) first
        used, nu = False, math.nan
        if has_aid:
            nu = aid_mm - s.depth_mm
            var = s.p_dd + p.r_aid_mm2
            if nu * nu <= p.gate_sigma * p.gate_sigma * var:
                s.rejected = 0
                used = True
            else:
                s.rejected += 1
        # (no reading: the count stands, so a wheel dropping out between bad readings still trips)
        teach = learn and used
        if teach:
            s.p_cc += p.q_compliance_s * self.dt_s
            self._update2(nu, 1.0, 0.0, p.r_aid_mm2)
        elif used:
            self._update1(nu, p.r_aid_mm2)
        # IID: depth + compliance x pin force; the compliance learned only beside a trusted wheel
        if math.isfinite(iid_pred_mm):
            nu_i = iid_pred_mm - (s.depth_mm + s.compliance_mm_kn * f)
            if teach:
                self._update2(nu_i, 1.0, f, p.r_iid_mm2)
            else:
                # the compliance held: its error is a bias of IID no averaging removes
                self._update1(nu_i, p.r_iid_mm2)
        # untaught, the compliance's error is a bias of the depth
        var_d = s.p_dd + (0.0 if teach else f * f * s.p_cc)
        return Estimate(s.depth_mm, math.sqrt(max(var_d, 0.0)), s.compliance_mm_kn, s.rejected >= p.trip_steps,
                        used, nu)

    def _update1(self, nu: float, r: float) -> None:
        """The depth alone (the compliance held, uncorrelated with it from here)."""
        s = self.s
        k = s.p_dd / (s.p_dd + r)
        s.depth_mm += k * nu
        s.p_dd -= k * s.p_dd
        s.p_dc = 0.0

    def _update2(self, nu: float, h_d: float, h_c: float, r: float) -> None:
        """The Kalman update of (depth, compliance) for innovation ``nu`` of a
        measurement h_d x depth + h_c x compliance with noise ``r``."""
        s = self.s
        ph_d = s.p_dd * h_d + s.p_dc * h_c
        ph_c = s.p_dc * h_d + s.p_cc * h_c
        var = h_d * ph_d + h_c * ph_c + r
        k_d, k_c = ph_d / var, ph_c / var
        s.depth_mm += k_d * nu
        s.compliance_mm_kn += k_c * nu
        # P - K (P H^T)^T: symmetric by construction
        s.p_dd -= k_d * ph_d
        s.p_dc -= k_d * ph_c
        s.p_cc -= k_c * ph_c
