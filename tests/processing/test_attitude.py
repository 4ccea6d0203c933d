"""Attitude, sinkage and the rigid-body depth changes."""

from __future__ import annotations

import math

import numpy as np
import pytest

from processing import attitude, tyres


def test_pitch_and_sinkage() -> None:
    # rear down 20 mm, front up 10 mm (changes positive downwards)
    p = attitude.pitch_deg(-10.0, 20.0, 3071.31)
    assert p == pytest.approx(math.degrees(math.asin(30 / 3071.31)))
    assert attitude.sinkage_mm(-10.0, 20.0) == 10.0
    assert attitude.effective_wheelbase_mm(3071.31, p) == pytest.approx(3071.31 * math.cos(math.radians(p)))
    assert attitude.pitch_deg(20.0, -10.0, 3071.31) < 0  # forwards is negative


def test_tine_and_ball_changes_are_signed_like_pitch(preset) -> None:  # type: ignore[no-untyped-def]
    for s in (-1.0, -0.2, 0.3, 1.5):
        tine = attitude.tine_depth_change_mm(s, preset)
        ball = attitude.ball_height_change_mm(s, preset)
        r = math.radians(s)
        assert tine == pytest.approx(2773.58 * math.sin(r) - 371.65 * (1 - math.cos(r)))
        assert ball == pytest.approx(1752.18 * math.sin(r) - 339.27 * (1 - math.cos(r)))
        assert math.copysign(1, tine) == math.copysign(1, s)
    assert attitude.tine_depth_change_mm(0.0, preset) == 0.0
    arr = attitude.tine_depth_change_mm(np.array([-1.0, 1.0]), preset)
    assert arr[0] == pytest.approx(attitude.tine_depth_change_mm(-1.0, preset))


def test_predicted_depth(preset) -> None:  # type: ignore[no-untyped-def]
    pred = attitude.predicted_depth_mm(400.0, 0.5, 10.0, preset)
    assert pred == pytest.approx(400 + attitude.tine_depth_change_mm(0.5, preset) + 5.0)
    aid = attitude.aid_corrected_mm(390.0, 0.5, preset)
    assert aid == pytest.approx(390 + 600 * math.sin(math.radians(0.5)))


def test_tyres() -> None:
    assert tyres.tyre_deflection_mm(13.0, 650.0) == pytest.approx(10.0)
    # 10 kN off an axle of two 500 N/mm tyres: 10 mm less deflection each, the rolling radius a third of it
    assert tyres.dynamic_radius_mm(890.0, -10.0, 500.0) == pytest.approx(890.0 + 10.0 / 3.0)
    assert tyres.dynamic_radius_mm(890.0, 13.0, 650.0, factor=0.3) == pytest.approx(887.0)
    assert tyres.dynamic_radius_mm(890.0, 13.0, 650.0, factor=1.0) == pytest.approx(880.0)  # the static radius
