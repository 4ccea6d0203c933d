"""Calibrations: the published conversions, and forward then backward returns the input."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from processing.calibration import (
    BridgeCal,
    EncoderCal,
    FuelMeterCal,
    KmbPinCal,
    LinearCal,
    PolyCal,
    adc_counts,
    is_monotonic,
    pin_force_worksheet_kn,
)

ELP = PolyCal((197.08859426, -169.0981867, 32.66445908), 2.59, 3.80, unit="deg")


def test_kmb_pin_reproduces_the_bench_worksheet() -> None:
    # F = (4.95 - U) / 0.0275: zero at half a 9.9 V supply, 27.5 mV/kN, pull reads lower
    pin = KmbPinCal(supply_v=9.9, range_kn=90.0, sign=-1.0)
    u = np.linspace(1.5, 7.5, 61)
    assert np.allclose(pin.to_eng(u), pin_force_worksheet_kn(u), atol=1e-9)
    assert pin.sensitivity_v_kn() == pytest.approx(0.0275)
    assert pin_force_worksheet_kn(4.95) == 0.0


def test_kmb_pin_preset_sensitivity_and_window() -> None:
    pin = KmbPinCal(supply_v=10.0, range_kn=90.0)
    assert pin.sensitivity_v_kn() * 1000 == pytest.approx(27.78, abs=0.01)  # 2.5 V over 90 kN
    lo, hi = pin.raw_window()
    # -1.5 F (tension) to +1.2 F (pressure): about 1.2-7.9 V at 10 V
    assert lo == pytest.approx(1.25) and hi == pytest.approx(8.0)
    # ratiometric: the same force at another supply reads the same
    assert pin.to_eng(pin.to_raw(30.0, supply_v=12.0), supply_v=12.0) == pytest.approx(30.0)


def test_bridge_from_table8() -> None:
    llr = BridgeCal(excitation_v=5.0, gain=1000.0, sensitivity_mv_kn=30.46)
    assert llr.to_eng(0.3046) == pytest.approx(10.0)
    assert llr.bridge_mv_v_kn() == pytest.approx(30.46 / 1000 / 5)
    # ratiometric: 4.9 V excitation gives 2 % less output for the same force
    assert llr.to_eng(0.3046 * 4.9 / 5.0, excitation_v=4.9) == pytest.approx(10.0)


def test_depth_wheel_table8() -> None:
    aid = LinearCal(zero_raw=0.5, sensitivity=0.01279, unit="mm")
    assert aid.to_eng(0.5 + 12.79 * 400 / 1000) == pytest.approx(400.0)


def test_alpha_polynomial_on_its_branch() -> None:
    # alpha = 32.66445908 U^2 - 169.0981867 U + 197.08859426
    assert ELP.to_eng(3.0) == pytest.approx(32.66445908 * 9 - 169.0981867 * 3 + 197.08859426)
    assert ELP.to_raw(ELP.to_eng(3.3)) == pytest.approx(3.3)
    assert not is_monotonic(ELP.coeffs, 2.0, 3.8)  # the vertex sits at 2.588 V
    with pytest.raises(ValueError, match="not monotonic"):
        PolyCal(ELP.coeffs, 2.0, 3.8)


def test_encoder_and_fuel_meter() -> None:
    wheel = EncoderCal(pulses_per_rev=128)
    assert wheel.to_eng(128.0, dt_s=1.0) == pytest.approx(2 * math.pi)
    sog = EncoderCal(pulses_per_rev=128, radius_mm=300.0)
    assert sog.to_eng(64.0, dt_s=0.5) == pytest.approx(math.pi * 0.3 * 2)
    fuel = FuelMeterCal(1.0)
    assert fuel.to_eng(10.0, dt_s=1.0) == pytest.approx(36.0)  # 10 cm3/s = 36 L/h


def test_adc_counts_clamp_to_range() -> None:
    lsb = 10.0 / 65535
    assert adc_counts(5.0, lsb) == round(5.0 / lsb)
    assert adc_counts(12.0, lsb) == 65535
    assert adc_counts(-1.0, lsb) == 0


CALS = [
    KmbPinCal(supply_v=10.0),
    KmbPinCal(supply_v=12.0, sign=1.0),
    BridgeCal(5.0, 1000.0, 24.81),
    LinearCal(0.3, 0.005),
    EncoderCal(128),
    EncoderCal(128, radius_mm=300.0),
    FuelMeterCal(1.0),
]


@pytest.mark.parametrize("cal", CALS, ids=lambda c: c.kind)
@given(x=st.floats(min_value=-150.0, max_value=150.0, allow_nan=False))
def test_forward_then_backward_returns_the_input(cal, x: float) -> None:  # type: ignore[no-untyped-def]
    assert cal.to_eng(cal.to_raw(x)) == pytest.approx(x, abs=1e-9)


@given(u=st.floats(min_value=2.59, max_value=3.80))
def test_poly_backward_then_forward(u: float) -> None:
    assert ELP.to_raw(ELP.to_eng(u)) == pytest.approx(u, abs=1e-9)


@pytest.mark.parametrize("cal", [*CALS, ELP], ids=lambda c: c.kind)
def test_vectorised_equals_scalar(cal) -> None:  # type: ignore[no-untyped-def]
    xs = np.linspace(2.6, 3.7, 23)
    vec = cal.to_eng(xs)
    assert isinstance(vec, np.ndarray)
    for x, v in zip(xs, vec, strict=True):
        s = cal.to_eng(float(x))
        assert isinstance(s, float)
        assert s == pytest.approx(v, abs=1e-12)
    back = cal.to_raw(vec)
    assert np.allclose(back, xs)


def test_a_chains_channels_converted_together_are_each_converted_alone() -> None:
    """``rows_to_eng`` (the calibrator converts a chain's channels of one kind
    in one pass) gives each row what its own ``to_eng`` gives, bit for bit."""
    import numpy as np

    from processing.calibration import BridgeCal, KmbPinCal, LinearCal

    rng = np.random.default_rng(4)
    raw = rng.normal(3.0, 2.0, (3, 10))
    lin = [LinearCal(0.3, 0.005), LinearCal(1.48, 0.005), LinearCal(0.5, 0.01279)]
    kmb = [KmbPinCal(), KmbPinCal(sign=1.0, range_kn=80.0, zero_fraction=0.45), KmbPinCal(supply_v=9.0)]
    bri = [BridgeCal(5.0, 1000.0, 24.81), BridgeCal(5.0, 1000.0, 30.46), BridgeCal(4.8, 800.0, 31.57, zero_v=0.01)]
    for i in range(3):
        assert np.array_equal(LinearCal.rows_to_eng(lin, raw)[i], lin[i].to_eng(raw[i]))
        assert np.array_equal(KmbPinCal.rows_to_eng(kmb, raw)[i], kmb[i].to_eng(raw[i]))
        assert np.array_equal(KmbPinCal.rows_to_eng(kmb, raw, 9.7)[i], kmb[i].to_eng(raw[i], supply_v=9.7))
        assert np.array_equal(BridgeCal.rows_to_eng(bri, raw)[i], bri[i].to_eng(raw[i]))
        assert np.array_equal(BridgeCal.rows_to_eng(bri, raw, 4.9)[i], bri[i].to_eng(raw[i], excitation_v=4.9))
