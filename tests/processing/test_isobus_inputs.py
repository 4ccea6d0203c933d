"""The isobus profile's adapter (processing.isobus_inputs) and the controller
core on it: 65093's position through the hitch map, its draft as Fx, slip
from 65096 against 65097, and the figures it cannot compute left NaN."""

from __future__ import annotations

import dataclasses
import math

import pytest

from processing.config import Config, ConfigError, load_preset, parse_config, preset_text
from processing.controller import ControllerCore
from processing.hitchmap import HitchMap
from processing.isobus_inputs import (
    DRAFT_N,
    GROUND,
    GROUND_SPEED,
    HITCH,
    NOT_COMPUTED,
    POSITION,
    WHEEL,
    WHEEL_SPEED,
    IsobusInputs,
)
from processing.validity import MISSING, OUT_OF_RANGE

#: a made-up map, not the simulator's: alpha = 20 - 0.4 pct over 2-98 %
MAP = HitchMap((20.0, -0.4), 2.0, 98.0)


def _isobus(preset: Config) -> Config:
    tr = dataclasses.replace(preset.tractor, profile="isobus", hitch_map_coeffs=MAP.coeffs,
                             hitch_map_pct_min=MAP.pct_min, hitch_map_pct_max=MAP.pct_max)  # fmt: skip
    return dataclasses.replace(preset, tractor=tr)


@pytest.fixture
def cfg() -> Config:
    return _isobus(load_preset("mf8480"))


def test_the_profile_needs_its_hitch_map() -> None:
    text = preset_text("mf8480").replace("[tractor]\n", '[tractor]\nprofile = "isobus"\n', 1)
    with pytest.raises(ConfigError, match="hitch_map_coeffs"):
        parse_config(text)
    ok = parse_config(text.replace("[tractor]\n", "[tractor]\nhitch_map_coeffs = [20.0, -0.4]\n", 1))
    assert ok.tractor.profile == "isobus" and ok.tractor.hitch_map_coeffs == (20.0, -0.4)
    assert load_preset("mf8480").tractor.profile == "retrofit"


def test_a_hitch_status_makes_one_linkage_sample(cfg: Config) -> None:
    a = IsobusInputs(cfg, "t")
    assert a.take(WHEEL, 0, {WHEEL_SPEED: (1.6, 0)}) is None
    assert a.take(GROUND, 0, {GROUND_SPEED: (1.44, 0)}) is None
    b = a.take(HITCH, 50_000_000, {POSITION: (30.0, 0), DRAFT_N: (38_500.0, 0)})
    assert b is not None and b.chain == "pots" and b.n == 1 and b.period_ns == 100_000_000
    assert b.channels["ELP"].value[0] == pytest.approx(20.0 - 0.4 * 30.0)
    assert b.channels["DRAFT"].value[0] == pytest.approx(38.5)
    assert (b.channels["VW"].value[0], b.channels["VG"].value[0]) == (1.6, 1.44)
    assert b.flagged is False
    # a position the map was not fitted over is not extrapolated: flagged, and counted
    b2 = a.take(HITCH, 150_000_000, {POSITION: (99.6, 0), DRAFT_N: (0.0, 0)})
    assert b2 is not None and b2.seq == 1
    assert math.isnan(b2.channels["ELP"].value[0]) and b2.channels["ELP"].flags[0] == OUT_OF_RANGE
    assert a.counts.outside_map == 1
    # the tractor's "not available" draft is flagged, not used; a speed 0.5 s old is missing
    b3 = a.take(HITCH, 700_000_000, {POSITION: (30.0, 0), DRAFT_N: (0.0, MISSING)})
    assert b3 is not None and math.isnan(b3.channels["DRAFT"].value[0]) and b3.channels["DRAFT"].flags[0]
    assert b3.channels["VW"].flags[0] & MISSING and math.isnan(b3.channels["VG"].value[0])
    assert a.counts.flagged == {"ELP": 1, "DRAFT": 1, "VW": 1, "VG": 1}


def _run(cfg: Config, seconds: float, pct: float, draft_n: float, vw: float, vg: float) -> ControllerCore:
    core = ControllerCore(cfg, "t")
    a = IsobusInputs(cfg, "t")
    core.derived_seen = []  # type: ignore[attr-defined]
    for k in range(int(seconds * 10)):
        t = k * 100_000_000
        a.take(WHEEL, t, {WHEEL_SPEED: (vw, 0)})
        a.take(GROUND, t, {GROUND_SPEED: (vg, 0)})
        b = a.take(HITCH, t + 5_000_000, {POSITION: (pct, 0), DRAFT_N: (draft_n, 0)})
        assert b is not None
        core.derived_seen.extend(core.feed(b).derived)  # type: ignore[attr-defined]
    return core


def test_the_core_steps_on_the_tractors_hitch_status(cfg: Config) -> None:
    # IID(alpha) of the preset's linkage at the set depth: the position that puts the tine there
    iid = cfg.linkage.iid_mm
    alpha = (400.0 - iid[0]) / iid[1]
    pct = (20.0 - alpha) / 0.4
    core = _run(cfg, 8.0, pct, 38_000.0, 1.6, 1.44)
    assert core.counts["commands"] == 80  # a control step per 65093
    assert core.lowered and core.pass_id == 1
    assert not core.active_fault_names()  # no retrofit chain is missed: they are absent, not late
    d = core.derived_seen[-1]  # type: ignore[attr-defined]
    m = d.values
    assert m["fx_kn"] == pytest.approx(38.0)
    assert m["slip_rear"] == pytest.approx(1.0 - 1.44 / 1.6)
    assert m["dbp_kw"] == pytest.approx(38.0 * 1.44)
    assert m["iid_pred_mm"] == pytest.approx(400.0, abs=0.01)  # IID itself: no attitude correction
    for k in NOT_COMPUTED:
        assert math.isnan(m[k]), k
    # IID only, less the compliance prior times the tractor's draft
    assert m["no_depth_wheel"] == 1.0
    c0 = core.estimator.p.compliance0_mm_kn
    assert m["depth_mm"] == pytest.approx(400.0 - c0 * 38.0, abs=1.0)


def test_a_flagged_position_holds_the_law(cfg: Config) -> None:
    core = _run(cfg, 3.0, 40.0, 30_000.0, 1.5, 1.4)
    assert not core.law_fault()
    a = IsobusInputs(cfg, "t")
    a.seq = 30
    a.take(WHEEL, 3_000_000_000, {WHEEL_SPEED: (1.5, 0)})
    a.take(GROUND, 3_000_000_000, {GROUND_SPEED: (1.4, 0)})
    b = a.take(HITCH, 3_000_000_000, {POSITION: (0.0, MISSING), DRAFT_N: (30_000.0, 0)})
    assert b is not None
    out = core.feed(b)
    assert [e.channel for e in out.events if e.kind == "fault_raised"] == ["ELP"]
    assert out.commands[-1].holding and core.law_fault()


def test_the_wheel_based_speed_is_corrected_on_a_headland(cfg: Config) -> None:
    a = IsobusInputs(cfg, "t")
    t = 0

    def step(pct: float, vw: float, vg: float) -> float:
        nonlocal t
        t += 100_000_000
        a.take(WHEEL, t, {WHEEL_SPEED: (vw, 0)})
        a.take(GROUND, t, {GROUND_SPEED: (vg, 0)})
        b = a.take(HITCH, t, {POSITION: (pct, 0), DRAFT_N: (0.0, 0)})
        assert b is not None
        return float(b.channels["VWC"].value[0])

    assert step(30.0, 1.6, 1.44) == 1.6  # uncorrected before the first headland
    for _ in range(30):  # a short headland (3 s) teaches nothing
        step(90.0, 2.0, 1.9)
    assert step(30.0, 1.6, 1.44) == 1.6 and a.headlands == 0
    for _ in range(60):  # implement out of the ground (IID < 0 at 90 %), both speeds up: zero slip
        step(90.0, 2.0, 1.9)
    step(30.0, 1.6, 1.44)  # back in work: the correction holds from the next sample
    assert a.headlands == 1 and a.wheel_factor == pytest.approx(0.95)
    assert step(30.0, 1.6, 1.44) == pytest.approx(1.6 * 0.95)
