"""The full model chain: calibrated channels -> forces, weight transfer,
attitude, depth, slip and power. One function for a float sample or numpy
arrays of samples alike; live control, replay, the simulator and the pass
summaries all call it."""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any, Generic

import numpy as np

from processing._num import FloatArray, N, is_scalar, polyval
from processing.config import Config


@dataclass(slots=True, kw_only=True)
class Channels(Generic[N]):
    """Calibrated channel values (a sample or arrays of samples)."""

    llp_kn: N
    rlp_kn: N
    ftl_kn: N
    llr_kn: N
    rlr_kn: N
    alpha_deg: N
    fah_mm: N
    rah_mm: N
    aid_mm: N  #: NaN where there is no depth wheel (or it is flagged)
    fos_rad_s: N
    fns_rad_s: N
    ros_rad_s: N
    rns_rad_s: N
    sog_m_s: N
    fuel_l_h: N


@dataclass(slots=True)
class Derived(Generic[N]):
    """Everything the models derive from one sample."""

    fx_kn: N
    fy_kn: N
    fx1_kn: N
    fx2_kn: N
    fx3_kn: N
    fy1_kn: N
    fy2_kn: N
    fy3_kn: N
    dzf_kn: N
    dzr_kn: N
    pitch_deg: N
    sinkage_mm: N
    iid_mm: N  #: quasi-static, from alpha alone
    iid_pred_mm: N  #: IID corrected for pitch and sinkage
    aid_corr_mm: N  #: depth wheel corrected for pitch (NaN without one)
    r_front_mm: N
    r_rear_mm: N
    slip_front: N
    slip_rear: N
    dbp_kw: N
    pde: N
    work_rate_ha_h: N
    fuel_l_h: N


@dataclass(frozen=True)
class ModelParams:
    """The configuration flattened into the constants the chain needs."""

    beta: tuple[float, ...]
    gamma: tuple[float, ...]
    theta: tuple[float, ...]
    iid: tuple[float, ...]
    cos_rho: float
    h1: float
    h2: float
    h3: float
    l1: float
    l2: float
    l3: float
    wheelbase: float
    fah_static: float
    rah_static: float
    r_front: float
    r_rear: float
    k_front_axle_kn_mm: float
    k_rear_axle_kn_mm: float
    tine_a: float
    tine_b: float
    lever: float
    engine_kw: float
    width_m: float
    free_body: bool = True  #: weight transfer by r x F (False: the study's Eq 3.12)
    rolling_factor: float = 1.0 / 3.0  #: rolling radius change per mm of tyre deflection

    @classmethod
    def from_config(cls, c: Config) -> ModelParams:
        t, lk, imp = c.tractor, c.linkage, c.implement
        return cls(
            lk.beta_deg,
            lk.gamma_deg,
            lk.theta_deg,
            lk.iid_mm,
            math.cos(math.radians(t.lift_rod_lean_deg)),
            t.h1_mm,
            t.h2_mm,
            t.h3_mm,
            t.l1_mm,
            t.l2_mm,
            t.l3_mm,
            t.wheelbase_mm,
            t.fah_static_mm,
            t.rah_static_mm,
            t.front_static_radius_mm,
            t.rear_static_radius_mm,
            t.tyres_per_axle * t.front_tyre_stiffness_n_mm / 1000.0,
            t.tyres_per_axle * t.rear_tyre_stiffness_n_mm / 1000.0,
            imp.tine_a_mm,
            imp.tine_b_mm,
            imp.depth_wheel_lever_mm,
            t.engine_power_kw,
            imp.width_m,
            t.weight_transfer == "free-body",
            t.rolling_radius_factor,
        )


_C355 = math.cos(math.radians(355.0))
_S355 = math.sin(math.radians(355.0))
_D2R = math.pi / 180.0
_R2D = 180.0 / math.pi


class _ScalarOps:
    """math functions for one sample."""

    sin = staticmethod(math.sin)
    cos = staticmethod(math.cos)
    tan = staticmethod(math.tan)

    @staticmethod
    def asin(x: float) -> float:
        return math.asin(x) if -1.0 <= x <= 1.0 else math.nan

    @staticmethod
    def sqrt(x: float) -> float:
        return math.sqrt(x) if x >= 0.0 else math.nan

    @staticmethod
    def axle_slip(v: float, omega1: float, omega2: float, r_mm: float) -> float:
        vt1 = omega1 * r_mm * 0.001
        vt2 = omega2 * r_mm * 0.001
        if vt1 == 0.0 or vt2 == 0.0:
            return math.nan
        return 1.0 - 0.5 * v * (1.0 / vt1 + 1.0 / vt2)


class _ArrayOps:
    """numpy functions for arrays of samples (call under np.errstate)."""

    sin = staticmethod(np.sin)
    cos = staticmethod(np.cos)
    tan = staticmethod(np.tan)
    asin = staticmethod(np.arcsin)
    sqrt = staticmethod(np.sqrt)

    @staticmethod
    def axle_slip(v: FloatArray, omega1: FloatArray, omega2: FloatArray, r_mm: FloatArray) -> FloatArray:
        # the mean of the two wheels' slips, 1 - v/2 (1/vt1 + 1/vt2), in fewer passes
        s: FloatArray = 1.0 - (500.0 * v / r_mm) * (1.0 / omega1 + 1.0 / omega2)
        s[~np.isfinite(s)] = np.nan
        return s


def evaluate(ch: Channels[N], p: ModelParams) -> Derived[N]:
    """Run every model on calibrated channels (a sample or arrays alike).

    The formulas are those of processing.forces, .attitude, .tyres and
    .traction (tests hold them equal), inlined over pre-flattened constants so
    that one scalar sample costs a few microseconds and arrays stay in numpy."""
    if is_scalar(ch.alpha_deg):
        return _evaluate(ch, p, _ScalarOps)  # type: ignore[no-any-return]
    n = int(np.size(ch.alpha_deg))
    with np.errstate(divide="ignore", invalid="ignore"):
        if n <= _CHUNK:
            return _evaluate(ch, p, _ArrayOps)  # type: ignore[no-any-return]
        # in cache-sized chunks: several times faster than whole-array passes
        ins = [np.asarray(getattr(ch, f), dtype=np.float64) for f in _CH_FIELDS]
        outs = [np.empty(n) for _ in _DER_FIELDS]
        for lo in range(0, n, _CHUNK):
            part = _evaluate(
                Channels(**{f: a[lo : lo + _CHUNK] for f, a in zip(_CH_FIELDS, ins, strict=True)}), p, _ArrayOps
            )
            for o, f in zip(outs, _DER_FIELDS, strict=True):
                o[lo : lo + _CHUNK] = getattr(part, f)
        return Derived(*outs)  # type: ignore[arg-type]


_CHUNK = 16384
_CH_FIELDS = tuple(f.name for f in fields(Channels))
_DER_FIELDS = tuple(f.name for f in fields(Derived))


def _evaluate(ch: Any, p: ModelParams, m: Any) -> Any:
    a = ch.alpha_deg
    beta = polyval(p.beta, a)
    gamma = polyval(p.gamma, a)
    th = polyval(p.theta, a) * _D2R
    ftl = ch.ftl_kn
    fx1 = ftl * m.cos(th)
    fy1 = ftl * m.sin(th)
    fx2 = ch.llp_kn + ch.rlp_kn
    fy2 = fx2 * m.tan(a * _D2R)
    flr = (ch.llr_kn + ch.rlr_kn) * p.cos_rho
    ab = (a + beta) * _D2R
    fx3 = flr * m.cos(ab)
    fy3 = flr * m.sin(ab)
    fx = fx1 + fx2 + fx3
    fy = fy1 + fy2 + fy3
    if p.free_body:
        # r x F of every link force about the rear contact (processing.forces.free_body_weight_transfer_kn)
        dzf = -(p.h1 * fx1 + p.l1 * fy1 + p.h2 * fx2 + p.l2 * fy2 + p.h3 * fx3 + p.l3 * fy3) / p.wheelbase
    else:
        # Eq 3.12 with its lift-arm correction of h3/l3 (processing.forces.published_weight_transfer_kn)
        h3 = p.h3 - gamma * _C355
        l3 = p.l3 - gamma * _S355
        dzf = (fx1 * p.h1 - fx2 * p.h2 - fx3 * h3 + fy1 * p.l1 - fy2 * p.l2 - fy3 * l3) / p.wheelbase
    dzr = fy - dzf
    d_fah = p.fah_static - ch.fah_mm
    d_rah = p.rah_static - ch.rah_mm
    sin_p = (d_rah - d_fah) / p.wheelbase  # sin(asin(x)) = x
    pitch = m.asin(sin_p) * _R2D
    cos_p = m.sqrt(1.0 - sin_p * sin_p)
    sink = d_fah + d_rah
    iid = polyval(p.iid, a)
    iid_pred = iid + (p.tine_a * sin_p - p.tine_b * (1.0 - cos_p)) + 0.5 * sink
    aid_corr = ch.aid_mm + p.lever * sin_p
    # rolling radius: a fraction of the tyres' extra deflection (processing.tyres.dynamic_radius_mm)
    r_f = p.r_front - p.rolling_factor * dzf / p.k_front_axle_kn_mm
    r_r = p.r_rear - p.rolling_factor * dzr / p.k_rear_axle_kn_mm
    v = ch.sog_m_s
    slip_f = m.axle_slip(v, ch.fos_rad_s, ch.fns_rad_s, r_f)
    slip_r = m.axle_slip(v, ch.ros_rad_s, ch.rns_rad_s, r_r)
    dbp = fx * v
    return Derived(
        fx,
        fy,
        fx1,
        fx2,
        fx3,
        fy1,
        fy2,
        fy3,
        dzf,
        dzr,
        pitch,
        sink,
        iid,
        iid_pred,
        aid_corr,
        r_f,
        r_r,
        slip_f,
        slip_r,
        dbp,
        dbp / p.engine_kw,
        v * p.width_m * 0.36,
        ch.fuel_l_h,
    )


def depth_inputs(
    alpha_deg: FloatArray, fah_mm: FloatArray, rah_mm: FloatArray, aid_mm: FloatArray, p: ModelParams
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """(IID, predicted IID, depth wheel corrected for pitch), mm: the part of
    :func:`evaluate` the control law needs, for arrays (tests hold them equal)."""
    d_fah = p.fah_static - fah_mm
    d_rah = p.rah_static - rah_mm
    sin_p = (d_rah - d_fah) / p.wheelbase
    with np.errstate(invalid="ignore"):
        cos_p = np.sqrt(1.0 - sin_p * sin_p)
    iid = polyval(p.iid, alpha_deg)
    iid_pred = iid + (p.tine_a * sin_p - p.tine_b * (1.0 - cos_p)) + 0.5 * (d_fah + d_rah)
    return iid, iid_pred, aid_mm + p.lever * sin_p
