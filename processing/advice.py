"""Advice for the operator from rolling averages over the pass."""

from __future__ import annotations

import math
from dataclasses import dataclass

from processing.traction import speed_for_power_m_s, work_rate_ha_h


@dataclass(frozen=True)
class Advice:
    """What the free power could do, from pass averages."""

    unused_power_kw: float
    power_per_tine_kw: float
    extra_tines: int
    speed_free_m_s: float
    work_rate_now_ha_h: float
    work_rate_at_speed_ha_h: float
    work_rate_with_tines_ha_h: float

    def lines(self) -> list[str]:
        """Short sentences for the display."""
        out = [f"{self.unused_power_kw:.0f} kW of wheel power unused; {self.power_per_tine_kw:.1f} kW per tine"]
        if self.extra_tines > 0:
            out.append(f"free power pulls {self.extra_tines} more tine(s): {self.work_rate_with_tines_ha_h:.2f} ha/h")
        if math.isfinite(self.speed_free_m_s) and self.speed_free_m_s > 0:
            out.append(
                f"free power allows {self.speed_free_m_s * 3.6:.1f} km/h: {self.work_rate_at_speed_ha_h:.2f} ha/h"
            )
        return out


def advise(
    dbp_kw: float,
    draught_kn: float,
    speed_m_s: float,
    wheel_power_kw: float,
    width_m: float,
    tines: int,
    max_tines: int,
) -> Advice:
    """Advice from mean drawbar power (kW), draught (kN) and speed (m/s).

    Extra tines are capped by the frame (``max_tines``); a wider set of tines
    is taken to widen the work in proportion (width per tine constant)."""
    unused = max(wheel_power_kw - dbp_kw, 0.0)
    per_tine = dbp_kw / tines if tines else math.nan
    extra = int(unused // per_tine) if per_tine and per_tine > 1e-6 else 0
    extra = max(0, min(extra, max_tines - tines))
    v_free = speed_for_power_m_s(wheel_power_kw, draught_kn)
    return Advice(
        unused_power_kw=unused,
        power_per_tine_kw=per_tine,
        extra_tines=extra,
        speed_free_m_s=v_free,
        work_rate_now_ha_h=work_rate_ha_h(speed_m_s, width_m),
        work_rate_at_speed_ha_h=work_rate_ha_h(v_free, width_m) if math.isfinite(v_free) else math.nan,
        work_rate_with_tines_ha_h=work_rate_ha_h(speed_m_s, width_m * (tines + extra) / tines),
    )
