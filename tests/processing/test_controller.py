"""The controller core in the closed loop with the simulator (no bus)."""

from __future__ import annotations

import bisect
import itertools
import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fieldsim import Fault, FieldSpec, HitchSpec, SimSpec, SurfaceSpec
from processing.controller import ControllerCore
from processing.kinematics import alpha_for_depth_deg
from trials.closedloop import fast_config, run


def _tlog_spec(preset, **kw):  # type: ignore[no-untyped-def]
    return SimSpec(hitch=HitchSpec("tlog", alpha_for_depth_deg(400.0, preset.fit)), **kw)


def _work(preset, mode: str, passes: int, length: float, seed: int = 3):  # type: ignore[no-untyped-def]
    cfg = fast_config(preset)
    cfg = replace(cfg, control=replace(cfg.control, work_mode=mode, set_depth_mm=400.0))
    spec = _tlog_spec(preset, seed=seed, field=FieldSpec(passes=passes, length_m=length))
    depth, active, cmds = [], [], []
    for step in run(cfg, spec, True, derived=False):
        tr = step.truth
        m = (tr.pass_index >= 0) & (tr.along_m >= 15) & tr.lowered_cmd
        depth.append(tr.depth_mm[m])
        active.append(tr.valve_active[m])
        cmds += step.outputs.commands
    return np.concatenate(depth), np.concatenate(active), cmds


def test_corrects_toward_the_set_depth(preset) -> None:  # type: ignore[no-untyped-def]
    d, active, cmds = _work(preset, "depth", 2, 200.0)
    assert active.mean() > 0.99  # tlog drove the valve in work
    # the field's short undulations (2-5 m) are faster than any hitch: the law holds the mean
    assert abs(d.mean() - 400.0) < 15.0
    corr = [(a, b) for a, b in itertools.pairwise(cmds) if b.correcting and not b.holding]
    assert len(corr) >= 5
    for a, b in corr:  # each correction moves toward the set depth: deeper (volts up) when shallow
        assert (b.command_v - a.command_v > 0) == (b.depth_mm < b.set_depth_mm), (a, b)


def _law(preset, law: str):  # type: ignore[no-untyped-def]
    return replace(preset, control=replace(preset.control, law=law))


def test_fuel_mode_works_at_the_set_depth_not_the_middle_of_its_band(preset) -> None:  # type: ignore[no-untyped-def]
    """The study's law (``law = "study"``)."""
    d, _active, cmds = _work(_law(preset, "study"), "fuel", 1, 150.0)
    # the band is 320-400 mm; aiming at its middle once made this mode "work at 360 mm". Inside the band the
    # law leaves the set point's angle alone, and the simulated tine rides shallower than the rigid geometry
    # under draught, so the mode works between the middle and the set depth
    assert d.mean() > 360.0 + 5.0
    assert all(c.band_lo_mm == 320.0 and c.band_hi_mm == 400.0 for c in cmds if c.active)


def test_tracking_fuel_mode_spends_the_band_toward_its_floor(preset) -> None:  # type: ignore[no-untyped-def]
    """The tracking law's fuel mode works below the middle of its band (320-400 mm), where the draught is
    least, from the spread it plans for (``depth_spread_mm``), and never at the set depth."""
    d, _active, cmds = _work(_law(preset, "tracking"), "fuel", 1, 150.0)
    assert 320.0 < d.mean() < 360.0, d.mean()
    assert all(c.band_lo_mm == 320.0 and c.band_hi_mm == 400.0 for c in cmds if c.active)


@pytest.mark.slow
def test_tracking_fuel_mode_keeps_its_guarantee(preset) -> None:  # type: ignore[no-untyped-def]
    """The guarantee the fuel mode spends the band by: 95 % of the distance no shallower than the floor, on a
    150 m pass of seed 3 (where planning for the configured 15 mm spread gave 92.9 %) and of each held-out seed
    201-205. The law plans for the spread it measures (15 % wider), not the configured one."""
    for seed in (3, 201, 202, 203, 204, 205):
        d, _active, _cmds = _work(_law(preset, "tracking"), "fuel", 1, 150.0, seed=seed)
        assert np.mean(d >= 320.0) >= 0.95, (seed, np.mean(d >= 320.0))


def _fault_run(preset, kind: str, start: float = 40.0, dur: float = 4.0):  # type: ignore[no-untyped-def]
    # a tractor without power hop: the predicted depth then never strays 100 mm from the depth
    # wheel by itself, and the only faults are the injected one
    spec = _tlog_spec(
        preset, seed=4, field=FieldSpec(passes=1, length_m=120), faults=(Fault(kind, start, dur),),  # type: ignore[arg-type]
        surface=SurfaceSpec(hop_mm_kn=0.0),
    )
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
    """The study's law (``law = "study"``) without a depth wheel."""
    cfg = replace(_law(preset, "study"), sensors={k: v for k, v in preset.sensors.items() if k != "AID"})
    depth = _no_wheel_depth(cfg, 3, 80.0)
    # the law holds the predicted depth at the set depth; the tine rides shallower than the rigid
    # geometry by its compliance under draught, which no linkage sensor sees (the study's IID read about
    # 27 mm deeper than its depth wheel at 400 mm): 368 mm here, never deeper than set
    assert 400.0 - 50.0 < depth.mean() < 400.0, depth.mean()


def _no_wheel_depth(cfg, seed: int, length_m: float) -> np.ndarray:  # type: ignore[no-untyped-def]
    spec = _tlog_spec(cfg, seed=seed, field=FieldSpec(passes=1, length_m=length_m))
    d = []
    for step in run(fast_config(cfg), spec, True, derived=False):
        tr = step.truth
        m = (tr.pass_index >= 0) & (tr.along_m >= 15) & tr.lowered_cmd
        d.append(tr.depth_mm[m])
    return np.concatenate(d)


def _learning_run(cfg, seed: int):  # type: ignore[no-untyped-def]
    """Four 200 m passes with the depth wheel: what it taught (the last ``tine_compliance`` event)."""
    from processing.controller.estimator import Learnt

    spec = _tlog_spec(cfg, seed=seed, field=FieldSpec(passes=4, length_m=200.0))
    texts = [e.text for step in run(fast_config(cfg), spec, True, derived=False) for e in step.outputs.events
             if e.channel == "tine_compliance"]  # fmt: skip
    assert len(texts) == 4, texts  # one at the end of each pass
    learnt = Learnt.parse(texts[-1])
    assert learnt is not None and learnt.basis == "learnt"
    return learnt


@pytest.mark.slow
def test_tracking_without_a_depth_wheel_works_at_the_set_depth(preset) -> None:  # type: ignore[no-untyped-def]
    """Without a depth wheel the tracking law runs on IID and the compliance and climb lag a run with the wheel
    taught it (learnt on tuning seed 101): each single 200 m pass's mean true depth within 10 mm of the set
    depth (the issue's target), on fair seeds 1, 3, 5 and held-out 201, 202 (all ten in the controller page's
    comparison). Seeds 3 and 5 climb about 3.4 m along their pass: from the configured start (no lag) they run
    25-27 mm deep."""
    from processing.controller.estimator import config_with_learnt

    cfg = _law(preset, "tracking")
    learnt = _learning_run(cfg, 101)
    blind = config_with_learnt(replace(cfg, sensors={k: v for k, v in cfg.sensors.items() if k != "AID"}), learnt)
    means = {seed: float(_no_wheel_depth(blind, seed, 200.0).mean()) for seed in (1, 3, 5, 201, 202)}
    assert all(abs(m - 400.0) <= 10.0 for m in means.values()), means
    # the configured start, nothing learnt: the climbing seed runs deep (what the learning fixes)
    assert float(_no_wheel_depth(replace(blind, implement=cfg.implement), 3, 200.0).mean()) > 410.0


@given(
    values=st.lists(st.floats(-1e3, 1e3), min_size=30, max_size=200),
    block=st.integers(1, 37),
    steps=st.integers(1, 8),
)
def test_smoothing_window_is_the_mean_of_the_last_whole_steps(values: list[float], block: int, steps: int) -> None:
    from processing.controller.window import _Window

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


def test_pde_from_the_engines_own_power_where_eec1_tells_it(preset) -> None:  # type: ignore[no-untyped-def]
    from fieldsim.rig import SimRig
    from schemas.codec import derived_to_msg
    from trials.closedloop import calibrators, to_block

    cfg = fast_config(preset)
    core = ControllerCore(cfg)
    rig = SimRig(cfg, _tlog_spec(preset, seed=2, field=FieldSpec(passes=1, length_m=60)))
    cals, gseq = calibrators(cfg), [0]
    out = []
    while rig.t_ns < 32e9:
        _t, raws = rig.advance()
        if rig.t_ns > 20e9:
            core.engine(1500.0, 60.0)  # J1939 EEC1: 60 % of 1500 N m at 1500 rpm, 141.4 kW
        for b in sorted((to_block(r, cals, gseq) for r in raws), key=lambda b: b.chain == "pots"):
            out += core.feed(b).derived
    fixed = [d for d in out if d.t_ns < 19.5e9]
    engine = [d for d in out if d.t_ns > 21e9]
    in_work = [d for d in fixed if d.lowered and d.values["dbp_kw"] > 5]
    assert in_work and all(d.values["pde_engine"] == 0.0 for d in in_work)
    for d in in_work:  # the configured engine point, 236 kW
        assert d.values["pde"] == pytest.approx(d.values["dbp_kw"] / 236.0, rel=1e-6)
    late = [d for d in engine if d.lowered and d.values["dbp_kw"] > 5]
    assert late and all(d.values["pde_engine"] == 1.0 for d in late)
    for d in late:
        assert d.values["engine_kw"] == pytest.approx(141.37, abs=0.01)
        assert d.values["pde"] == pytest.approx(d.values["dbp_kw"] / d.values["engine_kw"], rel=1e-6)
    m = derived_to_msg(late[-1], "t", 1)
    assert m.pde_engine and m.engine_kw == pytest.approx(141.37, abs=0.01)
    # the advice of a deep pass: the maximum working speed, the frame's tine counts, no wider frame
    text = " ".join(late[-1].advice)
    assert "km/h" in text and "per tine" in text and "20.0 km/h" not in text


def _stream(preset, seconds: float):  # type: ignore[no-untyped-def]
    """The blocks of a simulated run with faults on every kind of input, as
    the publishers make them (the configured 10-sample blocks), in the order
    the simulated tractor delivers them, and the commands of a controller fed
    one block at a time."""
    from fieldsim.rig import SimRig
    from processing.blocks import ChainBlock, ChainCalibrator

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


#: J1939 EEC1 between blocks (s, rpm, % torque): fresh from 12 s, a flagged one (NaN) at 16.5 s, none after
_EEC1 = [(12.0 + 0.5 * k, 1500.0 + 10 * k, 60.0 - k) for k in range(9)] + [(16.5, math.nan, math.nan)]


def _engine_at(blocks):  # type: ignore[no-untyped-def]
    """{block index: (rpm, % torque)}: each EEC1 message comes before the first block at or after its time."""
    t0 = [b.t0_ns for b in blocks]
    return {bisect.bisect_left(t0, int(t * 1e9)): (rpm, pct) for t, rpm, pct in _EEC1}


def _key(outs):  # type: ignore[no-untyped-def]
    return [repr((o.commands, o.derived, o.events)) for o in outs]  # repr: exact floats, NaN as nan


def _feed_runs(core, blocks, engine, cuts):  # type: ignore[no-untyped-def]
    """``feed_many`` over runs of ``cuts`` blocks, a run also ending where an EEC1 message comes (the node's and
    verify's way: a message that is not a block ends the run)."""
    outs, i, k = [], 0, 0
    while i < len(blocks):
        if i in engine:
            core.engine(*engine[i])
        nxt = min([i + cuts[k % len(cuts)], *(j for j in engine if j > i)])
        outs += core.feed_many(blocks[i:nxt])
        i, k = nxt, k + 1
    return outs


def _deeper(preset):  # type: ignore[no-untyped-def]
    """The controller of the equivalence stream asked 40 mm deeper than the
    simulated hitch runs (the stream is open loop: nothing moves the hitch),
    so the law corrects in work whatever the simulator's spread (on the
    steadier hitch of issue 24 the tine stayed inside the band)."""
    return replace(preset, control=replace(preset.control, set_depth_mm=preset.control.set_depth_mm + 40.0))


@pytest.fixture(scope="module")
def stream(preset):  # type: ignore[no-untyped-def]
    """(blocks, EEC1 messages, what a controller fed them one at a time made of each block)."""
    blocks = _stream(preset, 21.0)
    engine = _engine_at(blocks)
    one = ControllerCore(_deeper(preset))
    want = []
    for i, b in enumerate(blocks):
        if i in engine:
            one.engine(*engine[i])
        want.append(one.feed(b))
    return blocks, engine, _key(want)


@settings(deadline=None, max_examples=8)
@given(cuts=st.lists(st.integers(1, 300), min_size=1, max_size=8))
def test_a_run_of_blocks_gives_what_they_give_one_at_a_time(stream, preset, cuts: list[int]) -> None:  # type: ignore[no-untyped-def]
    """``feed_many`` (verification, offline recordings, the simulated
    tractor's controller process) is ``feed`` (the live node), bit for bit,
    whatever the runs it is given: every fault kind, in work and on the
    headland, the law correcting toward the set depth, PDE from EEC1 and
    from the fixed engine point."""
    blocks, engine, want = stream
    assert _key(_feed_runs(ControllerCore(_deeper(preset)), blocks, engine, cuts)) == want


def test_the_equivalence_stream_covers_every_fault_kind(stream, preset) -> None:  # type: ignore[no-untyped-def]
    blocks, engine, _want = stream
    outs = _feed_runs(ControllerCore(_deeper(preset)), blocks, engine, [len(blocks)])
    events = [e for o in outs for e in o.events]
    raised = {e.channel for e in events if e.kind == "fault_raised"}
    assert {"LLP", "AID_PLAUSIBILITY", "ENCODERS", "GNSS", "ELP"} <= raised
    assert any(e.kind == "pass_started" for e in events)
    cmds = [c for o in outs for c in o.commands]
    assert any(c.correcting for c in cmds)
    lowered = [d for o in outs for d in o.derived if d.lowered]
    assert {d.values["pde_engine"] for d in lowered} == {0.0, 1.0}
    assert len(engine) == len(_EEC1)
