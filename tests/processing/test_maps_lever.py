"""The antenna-to-tine lever arm, hand-checked at known headings."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from processing.maps.lever import heading_from_track, tine_position, yaw_rate_deg_s


@pytest.mark.parametrize(
    ("heading", "expect"),
    [
        (0.0, (100.5, 197.2)),  # north: tine 2.8 m south, 0.5 m east
        (90.0, (97.2, 199.5)),  # east: tine 2.8 m west, 0.5 m south
        (180.0, (99.5, 202.8)),  # south: tine 2.8 m north, 0.5 m west
        (270.0, (102.8, 200.5)),  # west: tine 2.8 m east, 0.5 m north
    ],
)
def test_lever_arm_at_the_four_headings(heading: float, expect: tuple[float, float]) -> None:
    e, n = tine_position(100.0, 200.0, heading, tine_behind_m=2.8, tine_right_m=0.5)
    assert isinstance(e, float)
    assert (e, n) == pytest.approx(expect, abs=1e-9)


def test_lever_arm_at_45_degrees() -> None:
    e, n = tine_position(0.0, 0.0, 45.0, 2.0, 0.0)
    assert (e, n) == pytest.approx((-math.sqrt(2), -math.sqrt(2)), abs=1e-12)


def test_opposite_passes_land_on_one_line_of_tines() -> None:
    """Antennas 5.6 m apart along the line on opposite passes: their tines coincide."""
    e1, n1 = tine_position(np.array([0.0]), np.array([52.8]), np.array([0.0]), 2.8)
    e2, n2 = tine_position(np.array([0.0]), np.array([47.2]), np.array([180.0]), 2.8)
    assert float(n1[0]) == pytest.approx(50.0)
    assert float(n2[0]) == pytest.approx(50.0)
    assert float(e1[0]) == pytest.approx(float(e2[0]))


@given(
    st.floats(-1e5, 1e5), st.floats(-1e5, 1e5), st.floats(0, 360), st.floats(0, 10), st.floats(-3, 3)
)
def test_the_arm_keeps_its_length_and_scalar_equals_array(e: float, n: float, h: float, b: float, r: float) -> None:
    te, tn = tine_position(e, n, h, b, r)
    assert math.hypot(te - e, tn - n) == pytest.approx(math.hypot(b, r), abs=1e-6)
    ae, an = tine_position(np.array([e]), np.array([n]), np.array([h]), b, r)
    assert float(ae[0]) == pytest.approx(te, abs=1e-6) and float(an[0]) == pytest.approx(tn, abs=1e-6)


def test_heading_from_a_track_and_its_rate() -> None:
    t = np.arange(200) * 0.1
    # a circle of 20 m radius driven anticlockwise at 2 m/s: 5.73 deg/s to the left
    ang = 2.0 * t / 20.0
    e, n = 20.0 * np.cos(ang), 20.0 * np.sin(ang)
    h = heading_from_track(e, n, half_window=2)
    # travelling anticlockwise the heading is the tangent: compass = 90 - (ang + 90) deg
    expect = (90.0 - np.degrees(ang + math.pi / 2)) % 360.0
    err = (h[5:-5] - expect[5:-5] + 180.0) % 360.0 - 180.0
    assert np.max(np.abs(err)) < 0.5
    yaw = yaw_rate_deg_s(h, t, half_window=5)
    assert np.median(yaw) == pytest.approx(-math.degrees(0.1), rel=0.02)


def test_a_standstill_keeps_the_last_heading() -> None:
    e = np.array([0.0, 1.0, 2.0, 2.0, 2.0, 2.0])
    n = np.zeros(6)
    h = heading_from_track(e, n, half_window=1)
    assert np.allclose(h, 90.0)
