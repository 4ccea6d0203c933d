"""The controller core in the closed loop with the simulator (no bus)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from processing.closedloop import fast_config, run
from processing.controller import ControllerCore
from processing.kinematics import alpha_for_depth_deg
from processing.simulator import Fault, FieldSpec, HitchSpec, SimSpec


def _tlog_spec(preset, **kw):  # type: ignore[no-untyped-def]
    return SimSpec(hitch=HitchSpec("tlog", alpha_for_depth_deg(400.0, preset.fit)), **kw)


def test_keeps_depth_inside_the_band(preset) -> None:  # type: ignore[no-untyped-def]
    spec = _tlog_spec(preset, seed=3, field=FieldSpec(passes=2, length_m=200))
    depth, active = [], []
    for step in run(fast_config(preset), spec, True, derived=False):
        tr = step.truth
        m = (tr.pass_index >= 0) & (tr.along_m >= 15) & tr.lowered_cmd
        depth.append(tr.depth_mm[m])
        active.append(tr.valve_active[m])
    d = np.concatenate(depth)
    assert np.concatenate(active).mean() > 0.99  # tlog drove the valve in work
    assert abs(d.mean() - 400.0) < 8.0
    assert np.mean(np.abs(d - 400.0) <= 20.0) >= 0.92  # two passes, one of them through a compacted patch


def _fault_run(preset, kind: str, start: float = 40.0, dur: float = 4.0):  # type: ignore[no-untyped-def]
    spec = _tlog_spec(preset, seed=4, field=FieldSpec(passes=1, length_m=120), faults=(Fault(kind, start, dur),))  # type: ignore[arg-type]
    cmds, events = [], []
    for step in run(fast_config(preset), spec, True, derived=False):
        cmds += step.outputs.commands
        events += step.outputs.events
        if step.truth.t_ns[-1] > (start + dur + 6) * 1e9:
            break
    return cmds, events


@pytest.mark.parametrize(
    ("kind", "channel"),
    [("pin_open", "LLP"), ("pot_stuck", "ELP"), ("depth_wheel_lift", "AID_PLAUSIBILITY")],
)
def test_linkage_fault_holds_and_recovers(preset, kind: str, channel: str) -> None:  # type: ignore[no-untyped-def]
    start, dur = 40.0, 4.0
    cmds, events = _fault_run(preset, kind, start, dur)
    raised = [e for e in events if e.kind == "fault_raised" and e.channel == channel]
    cleared = [e for e in events if e.kind == "fault_cleared" and e.channel == channel]
    assert raised and cleared, [(e.kind, e.channel) for e in events]
    t_raise, t_clear = raised[0].t_ns / 1e9, cleared[-1].t_ns / 1e9
    assert start - 0.1 <= t_raise <= start + 1.0
    assert start + dur - 0.1 <= t_clear <= start + dur + 2.0
    # the controller works on blocks (250 ms here): allow one block at each edge
    during = [c for c in cmds if t_raise + 0.3 < c.t_ns / 1e9 < start + dur]
    assert during and all(c.holding for c in during)
    assert len({round(c.command_v, 9) for c in during}) == 1  # the last good command, held
    # the law holds on until its smoothing windows hold samples from after the clearing alone
    window_s = ControllerCore(preset).flush_ns(channel) / 1e9
    assert window_s == (3.0 if channel == "ELP" else 0.5)  # the feed-forward window, or the depth window
    flushing = [c for c in cmds if t_clear + 0.05 < c.t_ns / 1e9 < t_clear + window_s - 0.05]
    assert flushing and all(c.holding for c in flushing)
    after = [c for c in cmds if c.t_ns / 1e9 > t_clear + window_s + 0.3]
    assert after and not any(c.holding for c in after)
    before = [c for c in cmds if 20 < c.t_ns / 1e9 < start - 0.3]
    assert before and not any(c.holding for c in before)


@pytest.mark.parametrize(("kind", "channel"), [("encoder_dropout", "ENCODERS"), ("gnss_loss", "GNSS")])
def test_display_fault_is_raised_but_depth_control_goes_on(preset, kind: str, channel: str) -> None:  # type: ignore[no-untyped-def]
    cmds, events = _fault_run(preset, kind)
    assert any(e.kind == "fault_raised" and e.channel == channel for e in events)
    assert any(e.kind == "fault_cleared" and e.channel == channel for e in events)
    assert not any(c.holding for c in cmds if c.t_ns > 20e9)


def test_settings_change_live(preset) -> None:  # type: ignore[no-untyped-def]
    core = ControllerCore(preset)
    ev = core.request(5, work_mode="fuel", origin="display")
    assert [e.kind for e in ev] == ["mode_changed"] and core.work_mode == "fuel"
    ev = core.request(6, set_depth_mm=300.0, enabled=False)
    assert [e.kind for e in ev] == ["settings_changed"] and core.set_depth_mm == 300.0 and not core.enabled
    ev = core.request(7, work_mode="turbo", set_depth_mm=-3.0)
    assert ev[0].kind == "rejected_input" and "turbo" in ev[0].text
    assert core.work_mode == "fuel" and core.set_depth_mm == 300.0


def test_no_depth_wheel_uses_predicted_depth(preset) -> None:  # type: ignore[no-untyped-def]
    cfg = replace(preset, sensors={k: v for k, v in preset.sensors.items() if k != "AID"})
    spec = _tlog_spec(cfg, seed=3, field=FieldSpec(passes=1, length_m=80))
    d = []
    for step in run(fast_config(cfg), spec, True, derived=False):
        tr = step.truth
        m = (tr.pass_index >= 0) & (tr.along_m >= 15) & tr.lowered_cmd
        d.append(tr.depth_mm[m])
    depth = np.concatenate(d)
    assert abs(depth.mean() - 400.0) < 25.0  # the prediction misses only the surface's own shape


@given(
    values=st.lists(st.floats(-1e3, 1e3), min_size=30, max_size=200),
    block=st.integers(1, 37),
    steps=st.integers(1, 8),
)
def test_smoothing_window_is_the_mean_of_the_last_whole_steps(values: list[float], block: int, steps: int) -> None:
    from processing.controller.core import _Window

    step = 5
    w = _Window(steps)
    a = np.array(values)
    got, want = [], []
    for lo in range(0, a.size, block):
        chunk = a[lo : lo + block]
        ends = np.array([i for i in range(chunk.size) if (lo + i + 1) % step == 0], dtype=np.int64)
        got += w.push(chunk, ends)
        for e in ends.tolist():
            g = lo + e + 1
            want.append(float(a[max(0, g - steps * step) : g].mean()))
    assert got == pytest.approx(want, rel=1e-9, abs=1e-6)


def _stream(preset, seconds: float):  # type: ignore[no-untyped-def]
    """The blocks of a simulated run with faults on every kind of input, as
    the publishers make them (the configured 10-sample blocks), in the order
    the simulated tractor delivers them, and the commands of a controller fed
    one block at a time."""
    from processing.blocks import ChainBlock, ChainCalibrator
    from processing.simrig import SimRig

    faults = (
        Fault("pin_open", 13.0, 0.6),
        Fault("depth_wheel_lift", 15.0, 1.5),
        Fault("encoder_dropout", 17.5, 0.5),
        Fault("gnss_loss", 11.0, 1.0),
        Fault("pot_stuck", 19.0, 0.8),
    )
    rig = SimRig(preset, _tlog_spec(preset, seed=8, field=FieldSpec(passes=1, length_m=60), faults=faults))
    cals = {c: ChainCalibrator(preset, c) for c in preset.chains if c != "gnss"}
    ctl = ControllerCore(preset)
    blocks, gseq = [], 0
    while rig.t_ns < seconds * 1e9:
        _tr, raws = rig.advance()
        for r in raws:
            if r.gnss is not None:
                b = ChainBlock("gnss", gseq, r.t0_ns, r.period_ns, 1, gnss=r.gnss)
                gseq += 1
            else:
                b = cals[r.chain].calibrate(r.t0_ns, r.counts, r.supply_v, r.excitation_v)
            blocks.append(b)
            for c in ctl.feed(b).commands:
                rig.sim.valve_command(rig.t_ns, c.command_v, c.active)
    return blocks


def _key(outs):  # type: ignore[no-untyped-def]
    return [repr((o.commands, o.derived, o.events)) for o in outs]  # repr: exact floats, NaN as nan


@pytest.fixture(scope="module")
def stream(preset):  # type: ignore[no-untyped-def]
    """(blocks, what a controller fed them one at a time made of each)."""
    blocks = _stream(preset, 21.0)
    one = ControllerCore(preset)
    return blocks, _key([one.feed(b) for b in blocks])


@settings(deadline=None, max_examples=8)
@given(cuts=st.lists(st.integers(1, 300), min_size=1, max_size=8))
def test_a_run_of_blocks_gives_what_they_give_one_at_a_time(stream, preset, cuts: list[int]) -> None:  # type: ignore[no-untyped-def]
    """``feed_many`` (verification, offline recordings) is ``feed`` (the live
    node), bit for bit, whatever the runs it is given: every fault kind, in
    work and on the headland."""
    stream, want = stream
    many = ControllerCore(preset)
    got, i, k = [], 0, 0
    while i < len(stream):
        n = cuts[k % len(cuts)]
        got += _key(many.feed_many(stream[i : i + n]))
        i, k = i + n, k + 1
    assert got == want


def test_the_equivalence_stream_covers_every_fault_kind(stream, preset) -> None:  # type: ignore[no-untyped-def]
    ctl = ControllerCore(preset)
    events = [e for o in ctl.feed_many(stream[0]) for e in o.events]
    raised = {e.channel for e in events if e.kind == "fault_raised"}
    assert {"LLP", "AID_PLAUSIBILITY", "ENCODERS", "GNSS", "ELP"} <= raised
    assert any(e.kind == "pass_started" for e in events)
