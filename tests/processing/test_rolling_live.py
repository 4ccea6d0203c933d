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

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import schemas
from fieldsim import FieldSpec, SimSpec
from processing.config import as_plain, config_from_plain
from processing.controller import ControllerCore
from processing.rolling import (
    SOURCES,
    RadiusCalibration,
    RadiusState,
    RadiusTracker,
    feed_calibrated,
    with_radius_tracker,
)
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


def _replay(cfg: Any, blocks: list[Any]) -> tuple[Any, list[tuple[int, RadiusState]]]:
    """The core after the blocks (fed 50 at a time) and its rolling-radius changes (t_ns, state)."""
    core = with_radius_tracker(ControllerCore(cfg, "t1"))
    changes = []
    for i in range(0, len(blocks), 50):
        for out in feed_calibrated(core, blocks[i : i + 50]):
            for e in out.events:
                if e.channel == "rolling_radius":
                    st = RadiusState.parse(e.text, e.t_ns)
                    assert st is not None
                    changes.append((e.t_ns, st))
    return core, changes


def test_a_wrong_radius_is_replaced_on_the_first_headland(stream: Any) -> None:
    cfg, spec, blocks, events = stream
    # the lead-in and the turn: one headland each (the field ends in work: no third)
    assert len(events) == 2
    states = [RadiusState.parse(e.text) for e in events]
    assert all(s is not None and s.basis == "calibrated" for s in states)
    first, last = states[0], states[-1]
    assert first is not None and last is not None
    assert (first.headlands, first.confidence, math.isinf(first.rel_std)) == (1, 0.0, True)
    assert last.headlands == 2
    r_true = spec.tyres.rear_rolling_radius_mm
    assert cfg.tractor.rear_static_radius_mm / r_true - 1.0 == pytest.approx(0.08)
    assert abs(first.rear_mm / r_true - 1.0) < 0.003 and abs(last.rear_mm / r_true - 1.0) < 0.003
    assert abs(last.front_mm / spec.tyres.front_rolling_radius_mm - 1.0) < 0.005
    assert last.ground_speed == "ground" and "radar/ground wheel" in last.describe()
    # the figures the events carry are the headlands' own: each headland's Σv/Σω referred to static load,
    # their distance-weighted mean, and the standard error of that mean over the two
    core, changes = _replay(cfg, blocks)
    cal = core.radius_tracker.rear
    assert len(cal.runs) == 2
    r = [1000.0 * sv / sw + cal.rolling_factor * dz / n / cal.axle_stiffness_kn_mm for sv, sw, dz, n in cal.runs]
    d = [sv for sv, _sw, _dz, _n in cal.runs]
    mean = (r[0] * d[0] + r[1] * d[1]) / (d[0] + d[1])
    rel = abs(r[0] - r[1]) / math.sqrt(2.0) / math.sqrt(2.0) / mean  # SD of two (ddof 1) = |a - b| / √2
    assert first.rear_mm == pytest.approx(r[0], abs=0.006) and last.rear_mm == pytest.approx(mean, abs=0.006)
    assert last.rel_std == pytest.approx(rel, rel=1e-5)
    assert last.confidence == pytest.approx(1.0 - 100.0 * rel, abs=1e-3)
    assert core.params.r_rear == pytest.approx(mean, rel=1e-12)
    assert [t for t, _st in changes] == [e.t_ns for e in events]


def test_a_single_headland_never_replaces_a_stored_calibration(stream: Any) -> None:
    # a stored calibration 0.2 % low with a relative error of 0.2 % (as `tlog record` starts from one): the
    # lead-in's estimate alone (no error of its own) leaves it; the turn's blends with it by inverse variance
    from processing.rolling import blend

    cfg, spec, blocks, events = stream
    configured = [RadiusState.parse(e.text) for e in events]
    run_own = configured[1]  # this run's own estimate after the turn (the start's radius does not enter it)
    assert run_own is not None
    prior_mm, prior_rel = 0.998 * spec.tyres.rear_rolling_radius_mm, 0.002
    stored = dataclasses.replace(cfg, tractor=dataclasses.replace(
        cfg.tractor, rear_static_radius_mm=prior_mm, rolling_radius_rel_std=prior_rel))  # fmt: skip
    core, changes = _replay(stored, blocks)
    assert core.radius_tracker.state.basis == "calibrated" and len(changes) == 1
    (t, st), = changes
    assert t == events[1].t_ns  # not at the lead-in's headland (events[0])
    est = core.radius_tracker.rear.estimate()
    assert est.radius_mm == pytest.approx(run_own.rear_mm, abs=0.006)
    wp, wn = 1.0 / prior_rel**2, 1.0 / est.rel_std**2
    want = (wp * prior_mm + wn * est.radius_mm) / (wp + wn)
    assert st.rear_mm == pytest.approx(want, abs=0.006) and core.params.r_rear == pytest.approx(want, rel=1e-12)
    assert st.rel_std == pytest.approx(1.0 / math.sqrt(wp + wn), rel=1e-5)
    assert prior_mm < st.rear_mm < est.radius_mm  # between the two, nearer the better known
    # the rule itself: no weight on either side replaces; a side with none never moves the other
    assert blend(900.0, math.inf, 950.0, math.inf) == (950.0, math.inf)
    assert blend(900.0, 0.002, 950.0, math.inf) == (900.0, 0.002)
    assert blend(900.0, math.inf, 950.0, 0.001) == (950.0, 0.001)
    assert blend(900.0, 0.002, 950.0, 0.002)[0] == pytest.approx(925.0)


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
    cut = part[-1].t_end_ns
    assert len(one[0]) == sum(1 for e in events if e.t_ns <= cut) >= 1
    assert one[0] == many[0]  # the same changes, at the same block
    assert len(one[1]) > 1000 and one[1] == many[1]  # every derived state's slip alike
    first = RadiusState.parse(one[0][-1][1])
    assert first is not None and one[2] == many[2] == pytest.approx(first.rear_mm, abs=0.006)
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


class _OneAtATime(RadiusCalibration):
    """The headland runs counted one sample at a time (the loop ``_count`` replaced): the reference."""

    def _count(self, t: Any, good: Any, v: Any, w: Any, dz: Any, src: Any) -> None:
        for i in range(t.size):
            ti = int(t[i])
            if not good[i]:
                self._bad_until = ti + self.window_ns
                self._close()
                continue
            if ti < self._bad_until:
                continue
            if self._run_t0 < 0:
                self._run_t0 = ti
            r = self._run
            r[0] += float(v[i])
            r[1] += float(w[i])
            r[2] += float(dz[i])
            r[3] += 1.0
            self._last_t = ti
            self.source = SOURCES[int(src[i])]


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 10_000), chunk=st.sampled_from([7, 250, 1000, 4000]))
def test_the_runs_are_counted_as_one_sample_at_a_time_would_to_the_bit(seed: int, chunk: int) -> None:
    # raised stretches of random length with random dropouts, float32 wheel speeds as the blocks carry them
    rng = np.random.default_rng(seed)
    n = 20_000
    t = np.arange(n, dtype=np.int64) * 1_000_000 + int(rng.integers(0, 10**9))
    # headlands of 1-4 s between work, some cut by a dropout
    raised = np.repeat(np.array([True, True, False, True, True, True, False, False, True, False] * 2), 1000)
    raised &= rng.random(n) > 0.0005
    v = 2.5 + rng.normal(0.0, 0.01, n)
    w1 = (v / 0.969 * (1.0 + rng.normal(0.0, 0.002, n))).astype(np.float32)
    w2 = (w1 * (1.0 + rng.normal(0.0, 0.002, n))).astype(np.float32)
    dz = rng.normal(0.0, 1.0, n)
    src = rng.integers(0, 3, n)
    cals = [c(969.0, 1.0 / 3.0, 0.5, window_ns=200_000_000, min_run_ns=300_000_000)
            for c in (RadiusCalibration, _OneAtATime)]  # fmt: skip
    for cal in cals:
        for i in range(0, n, chunk):
            s = slice(i, i + chunk)
            cal.feed(t[s], w1[s], w2[s], v[s], src[s], raised[s], dz[s])
    fast, ref = cals
    assert ref.runs and fast.runs == ref.runs  # exact: the same floats
    assert (fast._run, fast._run_t0, fast._last_t, fast._bad_until, fast.source) == (
        ref._run, ref._run_t0, ref._last_t, ref._bad_until, ref.source)  # fmt: skip


def test_the_live_stream_s_runs_are_the_same_to_the_bit(stream: Any) -> None:
    cfg, _spec, blocks, _events = stream
    core, _changes = _replay(cfg, blocks)
    fast = core.radius_tracker

    class EverySample(RadiusTracker):
        def _in_work_only(self) -> bool:
            return False  # no shortcut in work: every flush through the calibrations

    ref = EverySample(cfg)
    for axle in ("rear", "front"):
        old = getattr(ref, axle)
        setattr(ref, axle, _OneAtATime(old.configured_mm, old.rolling_factor, old.axle_stiffness_kn_mm,
                                       window_ns=old.window_ns))  # fmt: skip
    for b in blocks:
        ref.take(b)
    assert len(ref.rear.runs) == 2 and fast.rear.runs == ref.rear.runs and fast.front.runs == ref.front.runs
    assert fast.state == ref.state
    for a, b in ((fast.rear, ref.rear), (fast.front, ref.front)):
        assert (a._run, a._run_t0, a._last_t, a._bad_until) == (b._run, b._run_t0, b._last_t, b._bad_until)
        assert a.t_ns == b.t_ns
