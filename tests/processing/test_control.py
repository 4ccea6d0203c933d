"""The control law as a pure step."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from processing.control import ControlInputs, ControlLaw, ControlState, band_mm, control_step
from processing.kinematics import alpha_for_depth_deg


@pytest.fixture(scope="module")
def law(preset) -> ControlLaw:  # type: ignore[no-untyped-def]
    return ControlLaw.from_config(preset)


def test_bands() -> None:
    assert band_mm("work-rate", 400.0) == (300.0, 400.0)
    assert band_mm("fuel", 400.0) == (320.0, 400.0)
    assert band_mm("depth", 400.0) == (380.0, 420.0)
    with pytest.raises(ValueError, match="unknown work mode"):
        band_mm("turbo", 400.0)


def test_set_depth_through_the_lowering_calibration(law: ControlLaw) -> None:
    out, _ = control_step(
        law,
        ControlState(),
        ControlInputs(depth_mm=400.0, set_depth_mm=400.0, work_mode="depth", enabled=True, lowered=True, fault=False),
    )
    a = alpha_for_depth_deg(400.0)
    assert out.command_v == pytest.approx(5.0 + 0.16 * a)
    assert out.active and not out.correcting and not out.holding


def test_too_deep_raises_through_the_raising_calibration(law: ControlLaw) -> None:
    st0 = ControlState()
    out, st1 = control_step(
        law,
        st0,
        ControlInputs(
            depth_mm=450.0, set_depth_mm=400.0, work_mode="depth", enabled=True, lowered=True, fault=False, dt_s=0.01
        ),
    )
    assert out.correcting
    a = alpha_for_depth_deg(400.0)
    d_alpha = -(450.0 - 400.0) / 17.49792047 * 0.7  # 70 % of the error at once
    assert st1.correction_v == pytest.approx(0.15 * d_alpha)  # raising slope
    assert st1.correction_deg == pytest.approx(d_alpha)
    out2, st2 = control_step(
        law,
        ControlState(),
        ControlInputs(depth_mm=340.0, set_depth_mm=400.0, work_mode="depth", enabled=True, lowered=True, fault=False),
    )
    assert st2.correction_v > 0 and out2.command_v > 5.0 + 0.16 * a  # lowering


def test_waits_for_the_linkage_before_correcting_again(law: ControlLaw) -> None:
    _, s = control_step(
        law,
        ControlState(),
        ControlInputs(
            depth_mm=450.0, set_depth_mm=400.0, work_mode="depth", enabled=True, lowered=True, fault=False, dt_s=0.01
        ),
    )
    wait = 0.6 + 50 * 0.7 / 31.0  # dead time and travel
    assert s.wait_s == pytest.approx(wait)
    steps = 0
    while True:
        out, s2 = control_step(
            law,
            s,
            ControlInputs(
                depth_mm=450.0,
                set_depth_mm=400.0,
                work_mode="depth",
                enabled=True,
                lowered=True,
                fault=False,
                dt_s=0.01,
            ),
        )
        steps += 1
        if out.correcting:
            break
        assert s2.correction_v == s.correction_v
        s = s2
    assert steps == pytest.approx(wait / 0.01, abs=1)


def test_inside_the_band_no_correction(law: ControlLaw) -> None:
    # fuel mode: 20 % shallower is inside, deeper than set is not
    _, s = control_step(
        law,
        ControlState(),
        ControlInputs(depth_mm=330.0, set_depth_mm=400.0, work_mode="fuel", enabled=True, lowered=True, fault=False),
    )
    assert s.correction_v == 0.0
    out, s = control_step(
        law,
        ControlState(),
        ControlInputs(depth_mm=405.0, set_depth_mm=400.0, work_mode="fuel", enabled=True, lowered=True, fault=False),
    )
    assert out.correcting and s.correction_v < 0


def test_only_acts_enabled_and_lowered(law: ControlLaw) -> None:
    for enabled, lowered in ((False, True), (True, False)):
        out, s = control_step(
            law,
            ControlState(),
            ControlInputs(
                depth_mm=500.0, set_depth_mm=400.0, work_mode="depth", enabled=enabled, lowered=lowered, fault=False
            ),
        )
        assert not out.active and not out.correcting and s.correction_v == 0.0


def test_fault_holds_the_last_good_command(law: ControlLaw) -> None:
    out, s = control_step(
        law,
        ControlState(),
        ControlInputs(depth_mm=450.0, set_depth_mm=400.0, work_mode="depth", enabled=True, lowered=True, fault=False),
    )
    held, s2 = control_step(
        law,
        s,
        ControlInputs(depth_mm=100.0, set_depth_mm=400.0, work_mode="depth", enabled=True, lowered=True, fault=True),
    )
    assert held.holding and held.command_v == out.command_v
    assert s2.correction_v == s.correction_v
    back, _ = control_step(
        law,
        s2,
        ControlInputs(depth_mm=400.0, set_depth_mm=400.0, work_mode="depth", enabled=True, lowered=True, fault=False),
    )
    assert not back.holding


@given(
    depth=st.floats(allow_nan=True, allow_infinity=True),
    set_depth=st.floats(min_value=50.0, max_value=600.0),
    mode=st.sampled_from(["work-rate", "fuel", "depth"]),
    enabled=st.booleans(),
    lowered=st.booleans(),
    fault=st.booleans(),
    ff=st.floats(min_value=-500.0, max_value=500.0),
    steps=st.integers(1, 60),
)
def test_never_leaves_the_valve_range(law, depth, set_depth, mode, enabled, lowered, fault, ff, steps) -> None:  # type: ignore[no-untyped-def]
    s = ControlState()
    for _ in range(steps):
        out, s = control_step(
            law,
            s,
            ControlInputs(
                depth_mm=depth,
                set_depth_mm=set_depth,
                work_mode=mode,
                enabled=enabled,
                lowered=lowered,
                fault=fault,
                feedforward_mm=ff,
            ),
        )
        assert law.v_min <= out.command_v <= law.v_max


@given(
    warm=st.floats(min_value=100.0, max_value=700.0),
    flagged_depth=st.floats(allow_nan=True, allow_infinity=True),
    mode=st.sampled_from(["work-rate", "fuel", "depth"]),
    ff=st.floats(min_value=-100.0, max_value=100.0),
)
def test_never_acts_on_a_flagged_input(law, warm, flagged_depth, mode, ff) -> None:  # type: ignore[no-untyped-def]
    out, s = control_step(
        law,
        ControlState(),
        ControlInputs(depth_mm=warm, set_depth_mm=400.0, work_mode=mode, enabled=True, lowered=True, fault=False),
    )
    for _ in range(5):
        held, s2 = control_step(
            law,
            s,
            ControlInputs(
                depth_mm=flagged_depth,
                set_depth_mm=400.0,
                work_mode=mode,
                enabled=True,
                lowered=True,
                fault=True,
                feedforward_mm=ff,
            ),
        )
        assert held.command_v == out.command_v
        assert (s2.correction_v, s2.correction_deg) == (s.correction_v, s.correction_deg)
        s = s2


def test_nan_depth_holds_even_unflagged(law: ControlLaw) -> None:
    out, _ = control_step(
        law,
        ControlState(),
        ControlInputs(
            depth_mm=math.nan, set_depth_mm=400.0, work_mode="depth", enabled=True, lowered=True, fault=False
        ),
    )
    assert out.holding


def test_after_a_hold_the_law_waits_for_the_linkage_afresh(law: ControlLaw) -> None:
    """Coming out of a hold, a depth far outside the band is not corrected at
    once: the linkage may have moved while the law held."""
    _, held = control_step(
        law,
        ControlState(),
        ControlInputs(depth_mm=400.0, set_depth_mm=400.0, work_mode="depth", enabled=True, lowered=True, fault=True),
    )
    assert held.holding
    shallow = ControlInputs(
        depth_mm=300.0, set_depth_mm=400.0, work_mode="depth", enabled=True, lowered=True, fault=False, dt_s=0.01
    )
    out, st = control_step(law, held, shallow)
    assert not out.correcting and not out.holding
    steps = 0
    while not out.correcting:
        out, st = control_step(law, st, shallow)
        steps += 1
        assert steps < 1000
    assert steps * 0.01 == pytest.approx(law.settle_s, abs=0.015)
