"""The hitch map: fitted on the simulated calibration drive (tlog reads the
ECU's 65093 frames through its DBC), judged against the simulator's own
rockshaft map on positions it was not fitted on, and on two seeds."""

from __future__ import annotations

import numpy as np
import pytest

from fieldsim import SimSpec
from fieldsim.ecu import CALIBRATION_STOPS_PCT, EcuSpec, position_pct
from processing.hitchmap import HitchMapError, fit_hitch_map
from trials.hitchmap import calibrate_on_sim


@pytest.mark.parametrize("seed", [41, 42, 43])  # 41, 42 seen while choosing the stops; 43 held out
def test_the_fitted_map_matches_the_simulators_own_within_a_third_of_a_degree(preset, seed: int) -> None:  # type: ignore[no-untyped-def]
    hm = calibrate_on_sim(preset, SimSpec(seed=seed))
    lk, spec = preset.linkage, EcuSpec()
    alpha = np.linspace(-15.0, 20.0, 71)  # between the stops, not on them
    pct = position_pct(alpha, spec, lk.alpha_min_deg, lk.alpha_max_deg)
    err = hm.alpha_deg(pct) - alpha
    assert np.nanmax(np.abs(err)) < 0.35
    assert hm.holdout_max_deg < 0.5 and hm.points == len(CALIBRATION_STOPS_PCT)
    for a in (-10.0, 0.0, 13.0):  # the inverse the hitch command uses
        p = hm.pct_for_alpha(a)
        assert float(hm.alpha_deg(p)) == pytest.approx(a, abs=0.02)


def test_a_linear_map_is_worse_than_the_quadratic_on_the_curved_sensor(preset) -> None:  # type: ignore[no-untyped-def]
    hm1 = calibrate_on_sim(preset, SimSpec(seed=41), EcuSpec(position_curve=0.15))
    from fieldsim.ecu import calibration_drive
    from trials.hitchmap import stop_positions

    stops = tuple(float(x) for x in range(95, 0, -5))
    frames, readings = calibration_drive(preset, SimSpec(seed=41), EcuSpec(position_curve=0.15), stops)
    lin = fit_hitch_map(np.asarray(stop_positions(frames, len(stops), 4.0)), np.asarray(readings), degree=1)
    assert lin.holdout_rms_deg > 2 * hm1.holdout_rms_deg


def test_too_few_stops_and_bad_pairs_are_refused() -> None:
    with pytest.raises(HitchMapError):
        fit_hitch_map(np.array([10.0, 20.0, np.nan, 40.0, 50.0]), np.array([1.0, 2.0, 3.0, np.nan, 5.0]))
    with pytest.raises(HitchMapError):  # not monotonic
        fit_hitch_map(np.arange(10.0), np.array([0, 1, 2, 3, 4, 4, 3, 2, 1, 0], dtype=float))
