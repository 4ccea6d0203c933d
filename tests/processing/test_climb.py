"""The climb rate from GNSS altitude (the depth estimator's lag term)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from processing.controller.climb import ClimbRate
from processing.controller.estimator import DepthEstimator, EstimatorParams, Learnt


def test_the_climb_is_the_slope_of_the_rtk_fixes_over_the_window() -> None:
    rng = np.random.default_rng(3)
    c = ClimbRate(window_s=20.0, min_fixes=50)
    for k in range(400):  # 40 s at 10 Hz: climbing 25 mm/s for 30 s, then level
        t = k * 100_000_000
        alt = 100.0 + 0.025 * min(k / 10.0, 30.0) + rng.normal(0.0, 0.02)
        # one fix in ten a float fix (decimetres out): not used
        c.push(t, alt + (0.5 if k % 10 == 3 else 0.0), 5 if k % 10 == 3 else 4)
        if k == 290:
            assert c.rate_mm_s(t) == pytest.approx(25.0, abs=1.5)
    assert abs(c.rate_mm_s(399 * 100_000_000)) < 20.0  # half the window level by then
    assert math.isnan(c.rate_mm_s(399 * 100_000_000 + 2_000_000_000))  # no fix for 2 s: stale


def test_too_few_fixes_and_after_a_reset_the_climb_is_unknown() -> None:
    c = ClimbRate(window_s=20.0, min_fixes=50)
    for k in range(49):
        c.push(k * 100_000_000, 100.0 + 0.001 * k, 4)
    assert math.isnan(c.rate_mm_s(48 * 100_000_000))
    c.push(49 * 100_000_000, 100.049, 4)
    assert c.rate_mm_s(49 * 100_000_000) == pytest.approx(10.0, rel=1e-6)
    c.reset()
    c.push(50 * 100_000_000, 100.05, 4)
    assert math.isnan(c.rate_mm_s(50 * 100_000_000))


def test_the_lag_is_learnt_beside_a_wheel_and_used_without_one() -> None:
    """IID reads the tine compliance x pin force shallower and lag x climb deeper: a wheel teaches both (the
    fit starts from the prior), and without the wheel the depth on a climb is right within a few mm."""
    rng = np.random.default_rng(5)
    true_c, true_lag = 0.40, 0.9
    est = DepthEstimator(EstimatorParams(compliance0_mm_kn=0.43, lag0_s=0.0, lag0_sd_s=1.0))
    for k in range(60_000):  # 10 min of 10 ms steps, climbing and descending
        w = 25.0 * math.sin(2 * math.pi * k / 6000.0)
        f = 70.0 + 8.0 * math.sin(2 * math.pi * k / 1700.0)
        depth = 400.0 + 10.0 * math.sin(2 * math.pi * k / 900.0)
        iid = depth + true_c * f - true_lag * w + rng.normal(0, 10.0)
        est.step(depth, iid, depth + rng.normal(0, 4.0), f, climb_mm_s=w)
    learnt = est.learnt()
    assert learnt.basis == "learnt" and learnt.taught_s == pytest.approx(600.0)
    assert learnt.compliance_mm_kn == pytest.approx(true_c, abs=0.02)
    assert learnt.lag_s == pytest.approx(true_lag, abs=0.05)
    back = Learnt.parse(learnt.text())
    assert back is not None and back.lag_s == pytest.approx(learnt.lag_s, rel=1e-5)
    blind = DepthEstimator(back.params(est.p))
    out = []
    for _ in range(3000):  # climbing 25 mm/s, no wheel
        iid = 400.0 + true_c * 70.0 - true_lag * 25.0
        out.append(blind.step(400.0, iid, math.nan, 70.0, climb_mm_s=25.0))
    assert out[-1].depth_mm == pytest.approx(400.0, abs=3.0)
    # the lag's own uncertainty times the climb is part of the estimate's spread
    assert out[-1].depth_std_mm >= 25.0 * back.lag_sd_s
    # the configured start (no lag) is 22 mm out on the same climb
    assert DepthEstimator().step(400.0, iid, math.nan, 70.0, climb_mm_s=25.0).depth_mm < 380.0


def test_staleness_is_judged_in_the_control_steps_clock_not_the_receivers() -> None:
    """A retrofit stamps the pots by the board's clock (from power-up) and the fixes in UTC: a fix's time
    says nothing of when the control step last heard one."""
    c = ClimbRate(window_s=20.0, min_fixes=50)
    utc0, board0 = 1_780_000_000 * 10**9, 5 * 10**9
    for k in range(100):
        c.push(utc0 + k * 100_000_000, 100.0 + 0.002 * k, 4, now_ns=board0 + k * 100_000_000)
    last = board0 + 99 * 100_000_000
    assert c.rate_mm_s(last + 500_000_000) == pytest.approx(20.0, rel=1e-6)
    assert math.isnan(c.rate_mm_s(last + 2_000_000_000))  # the receiver silent for 2 s: stale


def test_a_lag_configured_with_sd_0_is_held_applied_and_never_taught() -> None:
    held = DepthEstimator(EstimatorParams(compliance0_mm_kn=0.0, lag0_s=1.0, lag0_sd_s=0.0))
    level = DepthEstimator(EstimatorParams(compliance0_mm_kn=0.0, lag0_s=1.0, lag0_sd_s=0.0))
    for _ in range(200):
        up = held.step(400.0, 400.0, math.nan, 50.0, climb_mm_s=30.0)
        flat = level.step(400.0, 400.0, math.nan, 50.0, climb_mm_s=0.0)
    assert up.depth_mm - flat.depth_mm == pytest.approx(30.0, abs=1.0)  # climbing 30 mm/s, 1 s late: 30 mm deeper
    # taught beside a wheel that reads IID less the held lag's share: the compliance stays 0, the lag 1 s
    for _ in range(3000):
        held.step(400.0, 400.0, 430.0, 50.0, climb_mm_s=30.0)
    assert held.s.lag_s == 1.0 and abs(held.s.compliance_mm_kn) < 0.05


def test_a_learnt_value_outside_its_keys_range_starts_the_next_run_within_it(preset) -> None:  # type: ignore[no-untyped-def]
    """The fit has no bounds: a lag learnt below 0 s would make the recording's configuration unloadable."""
    from processing.config import as_plain, config_from_plain
    from processing.controller.estimator import config_with_learnt

    cfg = config_with_learnt(preset, Learnt(-0.2, 0.05, -0.4, 0.3, "stored"))
    assert cfg.implement.pin_compliance_mm_kn == 0.0 and cfg.implement.tine_lag_s == 0.0
    assert cfg.implement.tine_lag_sd_s == 0.3
    assert config_from_plain(as_plain(cfg)).implement == cfg.implement  # the recording's configuration loads again
