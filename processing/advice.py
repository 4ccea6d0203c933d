"""Advice for the operator from rolling averages over the pass.

What the free power could do, with the physics a tractor engineer would use:

- The wheels' power now is the gross pull (draught plus motion resistance)
  at the wheels' theoretical speed, (D + R) V / (1 - s): drawbar power over
  the tractive efficiency TE = D / (D + R) (1 - s). The power not used is
  what the wheels could take beyond that.
- Speed: draught rises with speed by ASABE D497's speed term, D(S) = D0 (A +
  C S^2) / (A + C S0^2) with S in km/h (A = 226, C = 1.8 for a narrow-point
  sub-soiler), and slip rises with the gross pull (in proportion, from the
  slip measured now), so tractive efficiency falls. The advised speed is the
  one at which that takes the wheels' power, never above the implement's
  maximum working speed.
- Tines: the frame's width is fixed (the study's 3.3 m frame takes 1, 2, 3 or
  5 tines), so more tines change the spacing, not the worked width. The
  advice is the largest tine count the free power pulls at the present speed,
  each tine taking today's draught per tine (at the wider spacings this frame
  allows tines barely interact; closer tines share the soil's failure and
  take a little less, so the advice errs on the cautious side).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from processing.traction import work_rate_ha_h

#: slip assumed where the wheels' slip is not measured (the middle of the 8-15 % band)
NOMINAL_SLIP = 0.11


@dataclass(frozen=True)
class AdviceParams:
    """The tractor and implement facts the advice needs."""

    wheel_power_kw: float  #: power the wheels can take (engine point times driveline share)
    width_m: float
    tines: int
    tine_options: tuple[int, ...] = (1, 2, 3, 5)
    max_speed_km_h: float = 8.0
    speed_a: float = 226.0  #: ASABE D497 speed term A (narrow-point sub-soiler)
    speed_c: float = 1.8  #: ASABE D497 speed term C, per (km/h)^2
    motion_resistance_kn: float = 5.3  #: rolling resistance of the tractor and its load


@dataclass(frozen=True)
class Advice:
    """What the free power could do, from pass averages."""

    unused_power_kw: float
    wheel_power_now_kw: float
    tractive_efficiency: float
    power_per_tine_kw: float
    draught_per_tine_kn: float
    tines_now: int
    tines_free_power: int  #: the largest tine count the free power pulls (0 when even one is too many)
    speed_free_m_s: float  #: the speed the free power allows, capped at the maximum working speed
    speed_capped: bool  #: the cap, not the power, sets it
    work_rate_now_ha_h: float
    work_rate_at_speed_ha_h: float

    def lines(self) -> list[str]:
        """Short sentences for the display."""
        out = [
            f"{self.unused_power_kw:.0f} kW of wheel power unused "
            f"(tractive efficiency {100 * self.tractive_efficiency:.0f} %); "
            f"{self.draught_per_tine_kn:.1f} kN and {self.power_per_tine_kw:.1f} kW per tine"
        ]
        if self.tines_free_power > self.tines_now:
            out.append(
                f"free power pulls {self.tines_free_power} tines (now {self.tines_now}): "
                f"{self.draught_per_tine_kn:.1f} kN per tine, same width"
            )
        if math.isfinite(self.speed_free_m_s) and self.speed_free_m_s > 0:
            why = "the implement's maximum working speed" if self.speed_capped else "free power allows"
            out.append(
                f"{why}: {self.speed_free_m_s * 3.6:.1f} km/h, {self.work_rate_at_speed_ha_h:.2f} ha/h "
                f"(now {self.work_rate_now_ha_h:.2f})"
            )
        return out


def draught_at_speed_kn(draught_kn: float, speed_km_h: float, new_speed_km_h: float, a: float, c: float) -> float:
    """Draught (kN) at another speed by ASABE D497's speed term (A + C S^2)."""
    return draught_kn * (a + c * new_speed_km_h**2) / (a + c * speed_km_h**2)


def wheel_power_kw(draught_kn: float, speed_m_s: float, slip: float, resistance_kn: float) -> float:
    """Power the wheels deliver (kW): gross pull at the theoretical speed."""
    return (draught_kn + resistance_kn) * speed_m_s / (1.0 - slip)


def advise(
    dbp_kw: float,
    draught_kn: float,
    speed_m_s: float,
    slip: float,
    p: AdviceParams,
) -> Advice:
    """Advice from mean drawbar power (kW), draught (kN), ground speed (m/s)
    and rear-wheel slip (a fraction; NaN where unmeasured) over the pass."""
    s0 = slip if math.isfinite(slip) and 0.0 <= slip < 0.6 else NOMINAL_SLIP
    r = p.motion_resistance_kn
    ok = math.isfinite(draught_kn) and math.isfinite(speed_m_s) and draught_kn > 0.1 and speed_m_s > 0.05
    tines = max(p.tines, 1)
    per_tine = draught_kn / tines if ok else math.nan
    if not ok:
        return Advice(max(p.wheel_power_kw - dbp_kw, 0.0) if math.isfinite(dbp_kw) else math.nan, math.nan, math.nan,
                      dbp_kw / tines, per_tine, p.tines, 0, math.nan, False,
                      work_rate_ha_h(speed_m_s, p.width_m), math.nan)  # fmt: skip
    pull0 = draught_kn + r

    def slip_at(draught: float) -> float:
        return min(s0 * (draught + r) / pull0, 0.6)

    now = wheel_power_kw(draught_kn, speed_m_s, s0, r)
    te = draught_kn / pull0 * (1.0 - s0)
    # tines at the present speed
    best = 0
    for n in sorted(p.tine_options):
        d = per_tine * n
        if wheel_power_kw(d, speed_m_s, slip_at(d), r) <= p.wheel_power_kw:
            best = n
    # speed: bisection on the power the wheels take, which rises with speed
    s_now = speed_m_s * 3.6

    def power_at(s_kmh: float) -> float:
        d = draught_at_speed_kn(draught_kn, s_now, s_kmh, p.speed_a, p.speed_c)
        return wheel_power_kw(d, s_kmh / 3.6, slip_at(d), r)

    cap = p.max_speed_km_h
    if power_at(cap) <= p.wheel_power_kw:
        v, capped = cap, True
    else:
        lo, hi = 0.0, cap
        for _ in range(50):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if power_at(mid) <= p.wheel_power_kw else (lo, mid)
        v, capped = lo, False
    return Advice(
        unused_power_kw=max(p.wheel_power_kw - now, 0.0),
        wheel_power_now_kw=now,
        tractive_efficiency=te,
        power_per_tine_kw=dbp_kw / tines,
        draught_per_tine_kn=per_tine,
        tines_now=p.tines,
        tines_free_power=best,
        speed_free_m_s=v / 3.6,
        speed_capped=capped,
        work_rate_now_ha_h=work_rate_ha_h(speed_m_s, p.width_m),
        work_rate_at_speed_ha_h=work_rate_ha_h(v / 3.6, p.width_m),
    )
