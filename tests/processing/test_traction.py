"""Traction and power against the study's figures."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from processing import traction as tr
from processing.advice import advise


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


def test_advice() -> None:
    a = advise(dbp_kw=50.0, draught_kn=36.0, speed_m_s=5 / 3.6, wheel_power_kw=188.8, width_m=3.3, tines=3, max_tines=5)
    assert a.unused_power_kw == pytest.approx(138.8)
    assert a.power_per_tine_kw == pytest.approx(50 / 3)
    assert a.extra_tines == 2  # the frame holds 5
    assert a.speed_free_m_s == pytest.approx(188.8 / 36)
    assert a.work_rate_now_ha_h == pytest.approx(1.65)
    assert a.work_rate_with_tines_ha_h == pytest.approx(1.65 * 5 / 3)
    assert a.lines()


@given(
    f=st.floats(min_value=0.1, max_value=100.0),
    d=st.floats(min_value=50.0, max_value=600.0),
    d2=st.floats(min_value=50.0, max_value=600.0),
)
def test_square_law_round_trip(f: float, d: float, d2: float) -> None:
    assert tr.draught_at_depth_kn(tr.draught_at_depth_kn(f, d, d2), d2, d) == pytest.approx(f)
    arr = tr.draught_at_depth_kn(np.array([f]), np.array([d]), np.array([d2]))
    assert arr[0] == pytest.approx(tr.draught_at_depth_kn(f, d, d2))
