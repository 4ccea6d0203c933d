"""The soil-resistance index: its units by hand, the exponent fitted to a
field whose draught comes from a cone-index profile (no power law), and the
study's fallback where the depth hardly varies."""

from __future__ import annotations

import math

import numpy as np
import pytest

from processing.d497 import speed_term
from processing.maps.resistance import (
    SpeedTerm,
    cross_section_kpa,
    fit_depth_exponent,
    per_tine_kn,
    per_width_kn_m,
    resistance_index_kn,
    speed_normalised,
)


def test_a_pass_at_230_mm_reads_38_percent_low_under_the_square_law() -> None:
    """Draught following depth^2.86: the square law leaves (230/400)^0.86 = 0.621 of the truth."""
    f400 = 36.0
    f230 = f400 * (230 / 400) ** 2.86
    right = resistance_index_kn(f230, 230.0, 5 / 3.6, 2.86)
    square = resistance_index_kn(f230, 230.0, 5 / 3.6, 2.0)
    assert right == pytest.approx(36.0)
    assert 1 - square / right == pytest.approx(0.38, abs=0.005)


def test_the_index_in_its_four_units() -> None:
    r = 36.0
    assert per_width_kn_m(r, 3.3) == pytest.approx(10.909, abs=1e-3)
    assert per_tine_kn(r, 5) == pytest.approx(7.2)
    # 36 kN over 3.3 m x 0.4 m of worked cross-section
    assert cross_section_kpa(r, 3.3, 400.0) == pytest.approx(27.273, abs=1e-3)


def test_speed_normalisation_is_the_d497_factor() -> None:
    term = speed_term("winged")
    # 7.2 km/h against 5 km/h: (294 + 2.4 x 7.2^2) / (294 + 2.4 x 5^2) = 418.4 / 354
    assert speed_normalised(41.84, 2.0, 5 / 3.6, term) == pytest.approx(41.84 * 354 / 418.416, rel=1e-9)
    assert speed_normalised(30.0, 5 / 3.6, 5 / 3.6) == pytest.approx(30.0)
    assert term.factor(0.0) == 294.0
    # the default is the narrow point's, the preset's type
    assert SpeedTerm() == speed_term("narrow") and SpeedTerm().factor(10.0) == pytest.approx(226.0 + 180.0)


def test_shallow_work_has_no_index() -> None:
    r = resistance_index_kn(np.array([1.0, 10.0]), np.array([30.0, 300.0]), np.array([1.4, 1.4]), 2.8)
    assert math.isnan(float(r[0])) and math.isfinite(float(r[1]))


def _field(cone_index_draught, depths, n_blocks=60, per=120, seed=3):  # type: ignore[no-untyped-def]
    """Samples in blocks of different soil; depth varying about each block's set depth."""
    rng = np.random.default_rng(seed)
    d, f, b = [], [], []
    for k in range(n_blocks):
        soil = rng.lognormal(0.0, 0.15)
        for sd in depths:
            dd = sd + rng.normal(0, 12.0, per)
            d.append(dd)
            f.append(soil * cone_index_draught(dd) * rng.lognormal(0, 0.04, per))
            b.append(np.full(per, k))
    return np.concatenate(d), np.concatenate(f), np.concatenate(b)


def test_the_exponent_is_recovered_from_a_cone_index_profile(cone_index_draught) -> None:  # type: ignore[no-untyped-def]
    depth, draught, block = _field(cone_index_draught, (260.0, 340.0, 420.0))
    fit = fit_depth_exponent(draught, depth, block=block)
    # the profile's own log-log slope over the same depths, without noise or soil variation
    truth = np.polyfit(np.log(depth), np.log(cone_index_draught(depth)), 1)[0]
    assert fit.source == "fitted"
    assert fit.exponent == pytest.approx(truth, abs=max(3 * fit.stderr, 0.03))
    assert 0 < fit.stderr < 0.1
    assert "fitted to the field" in fit.label


def test_soil_that_differs_between_blocks_would_bias_a_fit_without_blocks(cone_index_draught) -> None:  # type: ignore[no-untyped-def]
    """Harder soil worked shallower (as draught control does): only the per-block fit stays true."""
    rng = np.random.default_rng(5)
    d, f, b = [], [], []
    for k in range(80):
        soil = rng.lognormal(0, 0.3)
        for sd in (300.0, 400.0):
            dd = sd / soil**0.3 + rng.normal(0, 10, 50)
            d.append(dd)
            f.append(soil * cone_index_draught(dd) * rng.lognormal(0, 0.03, 50))
            b.append(np.full(50, k))
    depth, draught, block = np.concatenate(d), np.concatenate(f), np.concatenate(b)
    truth = np.polyfit(np.log(depth), np.log(cone_index_draught(depth)), 1)[0]
    blocked = fit_depth_exponent(draught, depth, block=block)
    pooled = fit_depth_exponent(draught, depth)
    assert blocked.exponent == pytest.approx(truth, abs=0.1)
    assert abs(pooled.fitted_exponent - truth) > 0.3


def test_too_little_depth_variation_falls_back_to_the_study(cone_index_draught) -> None:  # type: ignore[no-untyped-def]
    depth, draught, block = _field(cone_index_draught, (400.0,))
    fit = fit_depth_exponent(draught, depth, block=block, control="position")
    assert fit.source == "study-draught-control"
    assert fit.exponent == 2.86
    assert math.isnan(fit.stderr)
    assert "depth varies too little" in fit.reason and "study's value" in fit.label
    assert math.isfinite(fit.fitted_exponent)  # the regression is still reported


@pytest.mark.parametrize(("control", "value"), [("draught", 2.86), ("mixed", 2.66)])
def test_under_the_tractors_draught_control_the_exponent_is_not_fitted(cone_index_draught, control: str,
                                                                        value: float) -> None:  # type: ignore[no-untyped-def]  # fmt: skip
    # depth varies enough to fit under position or tlog's control, and there it is fitted
    depth, draught, block = _field(cone_index_draught, (250.0, 330.0, 400.0))
    assert fit_depth_exponent(draught, depth, block=block, control="position").source == "fitted"
    assert fit_depth_exponent(draught, depth, block=block, control="tlog").source == "fitted"
    fit = fit_depth_exponent(draught, depth, block=block, control=control)
    assert fit.source == f"study-{control}-control" and fit.exponent == value and math.isnan(fit.stderr)
    assert "depth answers the soil" in fit.reason and f"tractor's {control} control" in fit.label
    # and why the commanded linkage angle cannot stand in as an instrument (docs/engineer/maps.md)
    assert "commanded linkage angle is no instrument" in fit.reason and "sets that from the draught" in fit.reason
    assert math.isfinite(fit.fitted_exponent)


def test_an_unknown_control_is_refused() -> None:
    with pytest.raises(ValueError, match="hitch control"):
        fit_depth_exponent(np.ones(3), np.ones(3), control="guessed")
