"""processing.depthcheck: the tine's compliance from a depth check's readings."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import stats

from processing.depthcheck import DepthCheckError, fit_compliance


def _readings(rng: np.random.Generator, c: float, n: int, spread_kn: float, probe_mm: float, offset_mm: float = 0.0):
    fx = 40.0 + rng.uniform(-spread_kn, spread_kn, n)
    depth = 380.0 + rng.normal(0.0, 15.0, n)  # the tine's true depth wanders
    iid = depth + offset_mm + c * fx  # IID - true depth = offset + c Fx
    measured = depth + rng.normal(0.0, probe_mm, n)
    return iid, fx, measured


@settings(max_examples=60, derandomize=True, deadline=None)
@given(
    c=st.floats(0.0, 3.0),
    n=st.integers(8, 40),
    spread=st.floats(5.0, 20.0),
    probe=st.floats(1.0, 12.0),
    seed=st.integers(0, 2**32 - 1),
)
def test_recovers_a_known_compliance_within_its_standard_error(
    c: float, n: int, spread: float, probe: float, seed: int
) -> None:
    fit = fit_compliance(*_readings(np.random.default_rng(seed), c, n, spread, probe))
    assert fit.readings == n and fit.model == "zero"
    assert fit.se_mm_kn > 0.0
    # six standard errors: a t of 6 at 7 degrees of freedom or more is well below one in a thousand
    assert abs(fit.compliance_mm_kn - c) <= 6.0 * fit.se_mm_kn


def test_the_standard_error_covers_as_a_t_distribution_says() -> None:
    """c +- se holds the true compliance as often as Student's t with n - 1 degrees of freedom says."""
    rng = np.random.default_rng(27)
    n, trials, c = 8, 4000, 0.4
    hit = 0
    for _ in range(trials):
        fit = fit_compliance(*_readings(rng, c, n, 10.0, 5.0))
        hit += abs(fit.compliance_mm_kn - c) <= fit.se_mm_kn
    want = stats.t.cdf(1.0, n - 1) - stats.t.cdf(-1.0, n - 1)
    assert abs(hit / trials - want) < 0.03, (hit / trials, want)


def test_the_offset_model_recovers_the_offset_and_the_compliance() -> None:
    rng = np.random.default_rng(3)
    fit = fit_compliance(*_readings(rng, 0.6, 30, 15.0, 4.0, offset_mm=-20.0), model="offset")
    assert abs(fit.compliance_mm_kn - 0.6) <= 5.0 * fit.se_mm_kn
    assert abs(fit.offset_mm + 20.0) <= 5.0 * fit.offset_se_mm
    # through zero, the offset goes into the compliance: -20 mm at about 40 kN is -0.5 mm/kN
    zero = fit_compliance(*_readings(np.random.default_rng(3), 0.6, 30, 15.0, 4.0, offset_mm=-20.0))
    assert zero.compliance_mm_kn < 0.3


def test_exact_readings_give_the_compliance_exactly() -> None:
    fx = np.array([30.0, 35.0, 40.0, 45.0, 50.0, 38.0])
    iid = np.full(6, 400.0)
    fit = fit_compliance(iid, fx, iid - 0.33 * fx)
    assert fit.compliance_mm_kn == pytest.approx(0.33, abs=1e-12)
    assert fit.se_mm_kn == pytest.approx(0.0, abs=1e-12) and fit.residual_rms_mm == pytest.approx(0.0, abs=1e-9)
    assert (fit.draught_min_kn, fit.draught_max_kn) == (30.0, 50.0)


def test_refuses_too_few_readings_saying_how_many() -> None:
    iid, fx, d = _readings(np.random.default_rng(1), 0.3, 4, 10.0, 5.0)
    with pytest.raises(DepthCheckError, match="4 usable readings: at least 5"):
        fit_compliance(iid, fx, d)
    iid, fx, d = _readings(np.random.default_rng(1), 0.3, 6, 10.0, 5.0)
    d[[0, 3]] = np.nan
    with pytest.raises(DepthCheckError, match=r"4 usable readings \(2 left out: a value not finite\)"):
        fit_compliance(iid, fx, d)
    fit = fit_compliance(iid, fx, d, min_readings=4)
    assert fit.readings == 4


def test_refuses_readings_without_a_spread_of_draught() -> None:
    iid, _fx, d = _readings(np.random.default_rng(2), 0.3, 10, 10.0, 5.0)
    with pytest.raises(DepthCheckError, match=r"draught spreads 0\.00 kN"):
        fit_compliance(iid, np.full(10, 42.0), d)
    with pytest.raises(DepthCheckError, match="below 1 kN"):
        fit_compliance(iid, 42.0 + np.linspace(-0.5, 0.5, 10), d)


def test_refuses_an_unknown_model_and_unequal_lengths() -> None:
    iid, fx, d = _readings(np.random.default_rng(2), 0.3, 10, 10.0, 5.0)
    with pytest.raises(DepthCheckError, match="model 'cubic'"):
        fit_compliance(iid, fx, d, model="cubic")
    with pytest.raises(DepthCheckError, match="unequal length"):
        fit_compliance(iid, fx[:9], d)
