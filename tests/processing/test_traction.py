"""Traction and power against the study's figures."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from processing import traction as tr
from processing.advice import AdviceParams, advise


def test_square_law_at_the_reference_pass() -> None:
    # block 1 plot 3, draught control, set 400 mm: 36.896 kN at 407.13 mm
    assert tr.draught_at_depth_kn(36.896, 407.13, 400.0) == pytest.approx(35.61, abs=0.01)
    assert tr.depth_error_energy_share(407.13, 400.0) == pytest.approx(0.035, abs=0.0005)
    # doubling depth gives four times the draught
    assert tr.draught_at_depth_kn(8.0, 200.0, 400.0) == pytest.approx(32.0)


def test_work_rate() -> None:
    assert tr.work_rate_ha_h(5.0 / 3.6, 3.3) == pytest.approx(1.65)


def test_drawbar_power_and_pde() -> None:
    assert tr.drawbar_power_kw(36.0, 5 / 3.6) == pytest.approx(50.0)
    assert tr.engine_power_kw(1500.0, 1500.0) == pytest.approx(235.6, abs=0.1)
    assert tr.power_delivery_efficiency(50.0, 236.0) == pytest.approx(50 / 236)


def test_fuel() -> None:
    assert tr.fuel_rate_l_h(10.0) == pytest.approx(36.0)
    assert tr.fuel_per_hectare_l_ha(33.0, 1.65) == pytest.approx(20.0)
    assert tr.drawbar_energy_per_litre_kwh_l(50.0, 25.0) == pytest.approx(2.0)
    assert math.isnan(tr.fuel_per_hectare_l_ha(10.0, 0.0))


def test_slip() -> None:
    # wheel turning at omega with radius r covers omega r; 12 % slower ground speed is 12 % slip
    assert tr.wheel_slip(0.88 * 1.6 * 0.89, 1.6, 890.0) == pytest.approx(0.12)
    assert math.isnan(tr.wheel_slip(1.0, 0.0, 890.0))
    s = tr.wheel_slip(np.array([1.0, 1.0]), np.array([0.0, 2.0]), np.array([500.0, 500.0]))
    assert math.isnan(s[0]) and s[1] == pytest.approx(0.0)


PARAMS = AdviceParams(wheel_power_kw=188.8, width_m=3.3, tines=3, motion_resistance_kn=5.5)


def test_advice_speed_has_the_speed_term_and_tractive_efficiency() -> None:
    # 36 kN at 5 km/h, 12 % slip: the wheels deliver (36 + 5.5) x 1.389 / 0.88 = 65.5 kW now
    a = advise(dbp_kw=50.0, draught_kn=36.0, speed_m_s=5 / 3.6, slip=0.12, p=PARAMS)
    assert a.wheel_power_now_kw == pytest.approx(41.5 * (5 / 3.6) / 0.88)
    assert a.unused_power_kw == pytest.approx(188.8 - a.wheel_power_now_kw)
    assert a.tractive_efficiency == pytest.approx(36.0 / 41.5 * 0.88)
    # plenty of power: the implement's maximum working speed sets it, not 188.8 / 36 = 18.9 km/h
    assert a.speed_capped and a.speed_free_m_s * 3.6 == pytest.approx(8.0)
    assert a.work_rate_at_speed_ha_h == pytest.approx(8.0 / 3.6 * 3.3 * 0.36)
    assert a.lines() and "maximum working speed" in " ".join(a.lines())


def test_advised_speed_takes_the_wheels_power() -> None:
    p = AdviceParams(wheel_power_kw=100.0, width_m=3.3, tines=3, motion_resistance_kn=5.5, max_speed_km_h=12.0)
    a = advise(dbp_kw=50.0, draught_kn=36.0, speed_m_s=5 / 3.6, slip=0.12, p=p)
    v = a.speed_free_m_s * 3.6
    assert not a.speed_capped and 5.0 < v < 12.0
    d = 36.0 * (226 + 1.8 * v * v) / (226 + 1.8 * 25)  # ASABE D497: draught rises with speed
    slip = 0.12 * (d + 5.5) / 41.5  # and slip with the pull
    assert (d + 5.5) * (v / 3.6) / (1 - slip) == pytest.approx(100.0, rel=1e-6)
    # without the speed term and the slip the same power would promise more speed
    assert v < 100.0 * 0.88 / 41.5 * 3.6


def test_tine_advice_changes_the_spacing_not_the_width() -> None:
    a = advise(dbp_kw=50.0, draught_kn=36.0, speed_m_s=5 / 3.6, slip=0.12, p=PARAMS)
    assert a.draught_per_tine_kn == pytest.approx(12.0)
    assert a.tines_free_power == 5  # the frame takes 1, 2, 3 or 5: five tines of 12 kN fit in 188.8 kW
    assert a.work_rate_now_ha_h == pytest.approx(1.65)  # the width, and so the work rate, stays
    tight = advise(dbp_kw=50.0, draught_kn=36.0, speed_m_s=5 / 3.6, slip=0.12, p=replace(PARAMS, wheel_power_kw=80.0))
    assert tight.tines_free_power == 3  # five tines of 12 kN would need 112 kW: 3 is the most 80 kW pulls
    assert "5 tines" not in " ".join(tight.lines())


def test_advice_without_a_pull_says_nothing_wrong() -> None:
    a = advise(dbp_kw=0.0, draught_kn=0.0, speed_m_s=0.0, slip=math.nan, p=PARAMS)
    assert a.tines_free_power == 0 and math.isnan(a.speed_free_m_s)
    assert all("km/h" not in line for line in a.lines())


def test_pde_from_eec1() -> None:
    # 60 % of 1500 N m at 1500 rpm is 141.4 kW
    assert tr.eec1_engine_power_kw(1500.0, 60.0, 1500.0) == pytest.approx(141.37, abs=0.01)
    assert tr.power_delivery_efficiency(50.0, tr.eec1_engine_power_kw(1500.0, 60.0, 1500.0)) == pytest.approx(0.3537,
                                                                                                             abs=1e-4)


@given(
    f=st.floats(min_value=0.1, max_value=100.0),
    d=st.floats(min_value=50.0, max_value=600.0),
    d2=st.floats(min_value=50.0, max_value=600.0),
)
def test_square_law_round_trip(f: float, d: float, d2: float) -> None:
    assert tr.draught_at_depth_kn(tr.draught_at_depth_kn(f, d, d2), d2, d) == pytest.approx(f)
    arr = tr.draught_at_depth_kn(np.array([f]), np.array([d]), np.array([d2]))
    assert arr[0] == pytest.approx(tr.draught_at_depth_kn(f, d, d2))
