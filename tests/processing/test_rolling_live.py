"""The zero-slip rolling radius applied live (processing.rolling.RadiusTracker,
feed_calibrated): on the simulator's stream, whose tyres are its own, a
configured radius 8 % wrong is replaced on the first headland; the outcome is
the same however the blocks are grouped (as ``tlog verify`` needs); the
configuration can turn it off, and recordings from before it verify as they
were."""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import pytest

import schemas
from fieldsim import FieldSpec, SimSpec
from processing.config import as_plain, config_from_plain
from processing.controller import ControllerCore
from processing.rolling import RadiusState, RadiusTracker, feed_calibrated, with_radius_tracker
from schemas import pb
from schemas.codec import decode_values
from trials.slip import with_rear_radius

SEED = 47  # held out: not used in writing or tuning the tracker


@pytest.fixture(scope="module")
def stream(preset: Any) -> tuple[Any, SimSpec, list[Any], list[pb.Event]]:
    """The chain blocks of a short simulated field (2 passes of 25 m) and the
    controller's rolling-radius events, tlog configured 8 % above the simulator's tyre."""
    from logger.offline.simfile import simulated_messages

    spec = SimSpec(seed=SEED, field=FieldSpec(passes=2, length_m=25.0))
    cfg = with_rear_radius(preset, 1.08 * spec.tyres.rear_rolling_radius_mm)
    blocks, events = [], []
    for m in simulated_messages(cfg, spec, 600.0, "t1"):
        parts = m.key.split("/")
        if parts[-1] == "data" and parts[2] in schemas.CHAIN_TYPES:
            blocks.append(decode_values(parts[2], m.payload))
        elif m.key.endswith("/event/controller"):
            e = schemas.decode(pb.Event, m.payload)
            if e.channel == "rolling_radius":
                events.append(e)
    return cfg, spec, blocks, events


def test_a_wrong_radius_is_replaced_on_the_first_headland(stream: Any) -> None:
    cfg, spec, _blocks, events = stream
    assert len(events) >= 2  # the lead-in and the turn: one headland each
    states = [RadiusState.parse(e.text) for e in events]
    assert all(s is not None and s.basis == "calibrated" for s in states)
    first, last = states[0], states[-1]
    assert first is not None and last is not None
    assert first.headlands == 1 and first.confidence == 0.0 and last.headlands == len(events)
    r_true = spec.tyres.rear_rolling_radius_mm
    assert cfg.tractor.rear_static_radius_mm / r_true - 1.0 == pytest.approx(0.08)
    assert abs(first.rear_mm / r_true - 1.0) < 0.003 and abs(last.rear_mm / r_true - 1.0) < 0.003
    assert abs(last.front_mm / spec.tyres.front_rolling_radius_mm - 1.0) < 0.005
    assert last.ground_speed == "ground" and "radar/ground wheel" in last.describe()
    assert last.confidence > 0.5 and math.isfinite(last.rel_std)


def test_the_same_however_the_blocks_are_grouped(stream: Any) -> None:
    cfg, _spec, blocks, events = stream
    part = blocks[: len(blocks) // 2]  # past the lead-in's headland

    def run(group: int) -> tuple[list[tuple[int, str]], list[tuple[float, float]], float]:
        core = with_radius_tracker(ControllerCore(cfg, "t1"))
        ev, slip = [], []
        for i in range(0, len(part), group):
            for out in feed_calibrated(core, part[i : i + group]):
                ev += [(e.t_ns, e.text) for e in out.events if e.channel == "rolling_radius"]
                slip += [(d.values["slip_rear"], d.values["slip_front"]) for d in out.derived]
        return ev, slip, core.params.r_rear

    one, many = run(1), run(700)
    assert one[0] and one[0] == many[0]  # the same changes, at the same block
    assert one[1] == many[1]  # every derived state's slip alike
    assert one[2] == many[2] != cfg.tractor.rear_static_radius_mm
    assert [t for t, _ in one[0]] == [e.t_ns for e in events[: len(one[0])]]


def test_off_by_configuration_and_for_recordings_from_before(stream: Any) -> None:
    cfg, _spec, blocks, _events = stream
    off = dataclasses.replace(cfg, tractor=dataclasses.replace(cfg.tractor, rolling_radius_calibration=False))
    core = with_radius_tracker(ControllerCore(off, "t1"))
    outs = feed_calibrated(core, blocks[: len(blocks) // 2])
    assert not [e for o in outs for e in o.events if e.channel == "rolling_radius"]
    assert core.params.r_rear == cfg.tractor.rear_static_radius_mm
    # a recording's configuration without the key: made before the live calibration, slip on the configured radius
    plain = as_plain(cfg)
    plain["tractor"].pop("rolling_radius_calibration")
    assert config_from_plain(plain).tractor.rolling_radius_calibration is False
    assert config_from_plain(as_plain(cfg)).tractor.rolling_radius_calibration is True


def test_the_state_reads_back_from_its_text(preset: Any) -> None:
    st = RadiusState(969.12, 738.4, "calibrated", 3, 0.0004, 0.96, "ground", 5)
    back = RadiusState.parse(st.text(), 5)
    assert back == dataclasses.replace(st, rear_mm=969.12, front_mm=738.4)
    assert RadiusState.parse("rear_mm=abc") is None and RadiusState.parse("") is None
    assert "configured" in RadiusState(965.0, 740.0, "configured").describe()
    with pytest.raises(ValueError, match="unknown radius basis"):
        RadiusTracker(preset, "guessed")
