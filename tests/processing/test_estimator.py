"""The tracking law's depth estimator on the simulated field: closer to the
simulator's true depth than the depth wheel or IID alone, near the truth on
IID and the learned compliance without a depth wheel, and a plausibility test
against its own uncertainty that does not trip on a clean pass (today's
100 mm check does) and still catches a lifted wheel within 0.5 s."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from fieldsim import Fault, FieldSpec, HitchSpec, SimSpec
from fieldsim.rig import SimRig
from processing.controller import ControllerCore, Outputs
from processing.controller.estimator import DepthEstimator
from processing.kinematics import alpha_for_depth_deg
from trials.closedloop import calibrators, fast_config, to_block

#: a long file: the test command starts it first (tests/conftest.py)
pytestmark = pytest.mark.slow


def _run(config, faults=(), seed=37, law="tracking", fast=True):  # type: ignore[no-untyped-def]
    """A 100 m pass closed through the controller; (truth t_ns, truth depth,
    per-step estimator inputs and estimates, events). ``fast``: the closed
    loop's larger blocks (the same loop; the simulated sensors' noise then
    falls differently, so the figures move by a mm or two)."""
    cfg = replace(config, control=replace(config.control, law=law))
    if fast:
        cfg = fast_config(cfg)
    hitch = HitchSpec(mode="tlog", dial=alpha_for_depth_deg(cfg.control.set_depth_mm, cfg.fit))
    spec = SimSpec(seed=seed, field=FieldSpec(passes=1, length_m=100.0), faults=faults, hitch=hitch)
    rig = SimRig(cfg, spec)
    cals = calibrators(cfg)
    ctrl = ControllerCore(cfg, derived=False)
    rows: list[tuple[float, ...]] = []
    orig = ctrl.estimator.step

    def step(iid, pred, aid, pins, learn=True, climb_mm_s=math.nan):  # type: ignore[no-untyped-def]
        est = orig(iid, pred, aid, pins, learn, climb_mm_s)
        rows.append((ctrl._last_step_ns, iid, pred, aid, pins, est.depth_mm, float(ctrl.lowered), climb_mm_s))
        return est

    ctrl.estimator.step = step  # type: ignore[method-assign]
    t, d, in_pass, events = [], [], [], []
    gseq = [0]
    while not rig.finished:
        truth, raws = rig.advance()
        out = Outputs()
        for b in sorted((to_block(r, cals, gseq) for r in raws), key=lambda b: b.chain == "pots"):
            out.extend(ctrl.feed(b))
        for c in out.commands:
            rig.sim.valve_command(c.t_ns, c.command_v, c.active)
        events += out.events
        t.append(truth.t_ns)
        d.append(truth.depth_mm)
        in_pass.append((truth.pass_index >= 0) & (truth.along_m >= 15.0) & truth.lowered_cmd)
    return np.concatenate(t), np.concatenate(d), np.concatenate(in_pass), np.array(rows), events


@pytest.fixture(scope="module")
def clean(preset):  # type: ignore[no-untyped-def]
    return _run(preset)


def _at(t, d, ok, rows):  # type: ignore[no-untyped-def]
    """The steps in the judged stretch of the pass and the true depth at each."""
    idx = np.searchsorted(t, rows[:, 0].astype(np.int64))
    idx = np.clip(idx, 0, t.size - 1)
    keep = ok[idx] & (rows[:, 6] > 0)
    return rows[keep], d[idx][keep]


def test_the_estimate_is_closer_to_the_true_depth_than_the_depth_wheel_or_iid_alone(clean) -> None:  # type: ignore[no-untyped-def]
    t, d, ok, rows, _ev = clean
    r, truth = _at(t, d, ok, rows)
    assert r.shape[0] > 3000  # most of a 100 m pass at 10 ms
    rms = lambda x: float(np.sqrt(np.mean((x - truth) ** 2)))  # noqa: E731
    est, aid, iid = rms(r[:, 5]), rms(r[:, 3]), rms(r[:, 2])
    assert est < aid and est < iid, (est, aid, iid)


def test_without_a_depth_wheel_the_mean_is_within_10_mm_once_the_compliance_is_learned(clean) -> None:  # type: ignore[no-untyped-def]
    t, d, ok, rows, _ev = clean
    r, truth = _at(t, d, ok, rows)
    half = r.shape[0] // 2
    # learn on the first half of the pass with the wheel, then run the second half on IID alone
    learner = DepthEstimator()
    for row in r[:half]:
        learner.step(row[1], row[2], row[3], row[4], climb_mm_s=row[7])
    blind = DepthEstimator(learner.learnt().params(learner.p))
    out = [blind.step(row[1], row[2], math.nan, row[4], climb_mm_s=row[7]) for row in r[half:]]
    est = np.array([e.depth_mm for e in out])
    assert abs(float(est.mean() - truth[half:].mean())) <= 10.0
    # and it says how uncertain it is: no narrower than with the wheel
    assert out[-1].depth_std_mm > learner.step(r[-1, 1], r[-1, 2], r[-1, 3], r[-1, 4], climb_mm_s=r[-1, 7]).depth_std_mm
    # the prior alone (nothing learned) is what the learning improves on
    prior = DepthEstimator()
    est0 = np.array([prior.step(row[1], row[2], math.nan, row[4], climb_mm_s=row[7]).depth_mm for row in r[half:]])
    assert abs(float(est.mean() - truth[half:].mean())) <= abs(float(est0.mean() - truth[half:].mean())) + 2.0


def _trips(events) -> list:  # type: ignore[no-untyped-def]
    return [e for e in events if e.kind == "fault_raised" and e.channel == "AID_PLAUSIBILITY"]


def test_no_false_plausibility_trip_on_a_clean_pass_where_the_100_mm_check_trips(preset, clean) -> None:  # type: ignore[no-untyped-def]
    assert _trips(clean[4]) == []
    study = _run(preset, law="study")
    assert len(_trips(study[4])) >= 3  # today's check on the same field (8 on the longer pass of issue 25)


def test_a_lifted_depth_wheel_is_caught_within_half_a_second(preset) -> None:  # type: ignore[no-untyped-def]
    at_s = 40.0
    # the appliance's own block sizes: the catch's latency is what is tested
    _t, _d, _ok, _rows, events = _run(preset, faults=(Fault("depth_wheel_lift", at_s, 2.0),), fast=False)
    trips = _trips(events)
    assert trips, "the lifted wheel was not caught"
    first = min(e.t_ns for e in trips) / 1e9
    assert at_s <= first <= at_s + 0.5


def test_without_a_depth_wheel_the_derived_state_and_its_recording_say_so(preset) -> None:  # type: ignore[no-untyped-def]
    """No ``[sensors.AID]``: every derived state in work says no_depth_wheel,
    and so does its recorded DerivedState; with the wheel fitted and clean it is not said."""
    import schemas
    from schemas.codec import derived_to_msg
    from trials.closedloop import run

    for fitted in (True, False):
        cfg = fast_config(replace(preset, control=replace(preset.control, law="tracking")))
        if not fitted:
            cfg = replace(cfg, sensors={k: v for k, v in cfg.sensors.items() if k != "AID"})
        hitch = HitchSpec(mode="tlog", dial=alpha_for_depth_deg(cfg.control.set_depth_mm, cfg.fit))
        spec = SimSpec(seed=5, field=FieldSpec(passes=1, length_m=40.0), hitch=hitch)
        derived = [d for step in run(cfg, spec, True) for d in step.outputs.derived if d.lowered]
        assert len(derived) > 500
        flags = {d.values["no_depth_wheel"] for d in derived}
        msgs = {
            schemas.decode(schemas.pb.DerivedState, schemas.encode(derived_to_msg(d, "t", 0))).no_depth_wheel
            for d in derived[::50]
        }
        assert flags == ({0.0} if fitted else {1.0}), flags
        assert msgs == {not fitted}
        assert all(math.isfinite(d.values["depth_std_mm"]) for d in derived)


def test_a_depth_wheel_wrong_from_the_start_of_a_pass_is_caught_and_teaches_nothing() -> None:
    """A wheel stuck at 150 mm from the first step of a pass, the tine at 400 mm: the first estimate comes
    from IID, so the wheel is tested against it (not taken as the estimate), tripped within 0.5 s, and the
    compliance it would have taught stays the prior's."""
    est = DepthEstimator()
    c0, pins_kn = est.s.compliance_mm_kn, 60.0
    iid = 400.0 + c0 * pins_kn  # the rigid geometry reads deeper than the tine by its compliance
    tripped_at = None
    for i in range(100):
        e = est.step(iid, iid, 150.0, pins_kn, learn=True)
        if e.implausible and tripped_at is None:
            tripped_at = i
    assert tripped_at is not None and tripped_at * est.dt_s <= 0.5, tripped_at
    assert abs(e.depth_mm - 400.0) < 20.0, e.depth_mm
    assert est.s.compliance_mm_kn == pytest.approx(c0)
