"""Traction, power, fuel and work rate; the square law of draught and depth."""

from __future__ import annotations

import math

import numpy as np

from processing._num import N, is_scalar, where


def wheel_slip(ground_speed_m_s: N, wheel_omega_rad_s: N, radius_mm: N) -> N:
    """Slip S = 1 - Va / Vt with Vt = omega r (r the dynamic loaded radius, mm).

    NaN where the wheel is not turning (slip is undefined there)."""
    vt = wheel_omega_rad_s * radius_mm / 1000.0
    if is_scalar(vt):
        return (1.0 - ground_speed_m_s / vt) if abs(vt) > 1e-6 else math.nan  # type: ignore[return-value]
    with np.errstate(divide="ignore", invalid="ignore"):
        s = 1.0 - ground_speed_m_s / vt
    return where(np.abs(vt) > 1e-6, s, np.nan)  # type: ignore[no-any-return]


def drawbar_power_kw(draught_kn: N, speed_m_s: N) -> N:
    """Drawbar power DBP = Fx * SOG (kW from kN and m/s)."""
    return draught_kn * speed_m_s


def power_delivery_efficiency(dbp_kw: N, engine_power_kw: float) -> N:
    """PDE = DBP / engine power (a fraction)."""
    return dbp_kw / engine_power_kw


def engine_power_kw(torque_nm: float, speed_rpm: float) -> float:
    """Engine power (kW) from torque (N m) and speed (rpm)."""
    return torque_nm * speed_rpm * 2.0 * math.pi / 60.0 / 1000.0


def eec1_engine_power_kw(speed_rpm: N, actual_torque_pct: N, reference_torque_nm: float) -> N:
    """Engine power (kW) from J1939 EEC1: engine speed (rpm) and actual engine
    percent torque, a percentage of the engine's reference torque (N m)."""
    return actual_torque_pct / 100.0 * reference_torque_nm * speed_rpm * (2.0 * math.pi / 60_000.0)


def unused_power_kw(dbp_kw: N, wheel_power_kw: float) -> N:
    """Power the wheels could still deliver (kW, never negative): an upper bound,
    since rolling resistance and slip take their share before the drawbar."""
    d = wheel_power_kw - dbp_kw
    if is_scalar(d):
        return max(float(d), 0.0)  # type: ignore[arg-type]
    return np.maximum(d, 0.0)  # type: ignore[no-any-return]


def power_per_tine_kw(dbp_kw: N, tines: int) -> N:
    """Drawbar power per tine (kW)."""
    return dbp_kw / tines


def extra_tines(unused_kw: N, per_tine_kw: N) -> N:
    """How many more tines the free power would pull (whole tines, >= 0)."""
    if is_scalar(per_tine_kw) and is_scalar(unused_kw):
        p = float(per_tine_kw)
        return float(math.floor(float(unused_kw) / p)) if p > 1e-9 else 0.0  # type: ignore[return-value]
    with np.errstate(divide="ignore", invalid="ignore"):
        n = np.floor(np.asarray(unused_kw) / np.asarray(per_tine_kw))
    return where(np.asarray(per_tine_kw) > 1e-9, np.maximum(n, 0.0), 0.0)  # type: ignore[no-any-return]


def speed_for_power_m_s(power_kw: N, draught_kn: N) -> N:
    """Speed (m/s) at which a draught (kN) that does not change with speed
    takes a given power (kW). Advice uses :func:`processing.advice.advise`,
    where draught rises with speed and tractive efficiency falls with slip."""
    if is_scalar(draught_kn):
        d = float(draught_kn)
        return float(power_kw) / d if d > 1e-6 else math.nan  # type: ignore[return-value]
    with np.errstate(divide="ignore", invalid="ignore"):
        v = power_kw / draught_kn
    return where(np.asarray(draught_kn) > 1e-6, v, np.nan)  # type: ignore[no-any-return]


def work_rate_ha_h(speed_m_s: N, width_m: float) -> N:
    """Work rate (ha/h) = SOG * width * 3600 / 10000."""
    return speed_m_s * width_m * 0.36


def fuel_rate_l_h(pulses_per_s: N, cm3_per_pulse: float = 1.0) -> N:
    """Fuel rate (L/h) from flow-meter pulses per second (3.6 x for 1 cm3 per pulse)."""
    return pulses_per_s * cm3_per_pulse * 3.6


def fuel_per_hectare_l_ha(fuel_l_h: N, work_rate: N) -> N:
    """Fuel per hectare (L/ha) from fuel rate (L/h) and work rate (ha/h)."""
    return _safe_div(fuel_l_h, work_rate)


def drawbar_energy_per_litre_kwh_l(dbp_kw: N, fuel_l_h: N) -> N:
    """Drawbar energy per litre of fuel (kWh/L)."""
    return _safe_div(dbp_kw, fuel_l_h)


def draught_at_depth_kn(draught_kn: N, depth_mm: N, new_depth_mm: N) -> N:
    """Draught (kN) at another depth by the square law: F2 = F1 (d2 / d1)^2."""
    return draught_kn * (new_depth_mm / depth_mm) ** 2


def depth_error_energy_share(depth_mm: N, set_depth_mm: N) -> N:
    """Share of draught (and drawbar energy) that working at ``depth_mm``
    instead of ``set_depth_mm`` costs: 1 - (set / depth)^2."""
    return 1.0 - (set_depth_mm / depth_mm) ** 2


def _safe_div(a: N, b: N) -> N:
    if is_scalar(b):
        bb = float(b)
        return float(a) / bb if abs(bb) > 1e-12 else math.nan  # type: ignore[return-value]
    with np.errstate(divide="ignore", invalid="ignore"):
        r = a / b
    return where(np.abs(b) > 1e-12, r, np.nan)  # type: ignore[no-any-return]
