"""fieldsim.depthprobe: a simulated depth check reads the simulator's own tine depth, with a probe error."""

from __future__ import annotations

import numpy as np

from fieldsim import FieldSpec, HitchSpec, SimSpec
from fieldsim.depthprobe import DepthProbe
from fieldsim.rig import SimRig
from fieldsim.truth import Truth


def _run(preset, probe: DepthProbe, passes: int) -> list[Truth]:  # type: ignore[no-untyped-def]
    spec = SimSpec(seed=4, field=FieldSpec(passes=passes, length_m=60.0), hitch=HitchSpec("position", 11.0))
    rig = SimRig(preset, spec)
    chunks = []
    while not rig.finished and len(probe.readings) < probe.expected:
        truth, _ticks = rig.advance_ticks()
        probe.add(truth, t0_ns=1000)
        chunks.append(truth)
    return chunks


def test_readings_are_the_true_depth_within_the_probe_error_at_their_spots(preset) -> None:  # type: ignore[no-untyped-def]
    probe = DepthProbe(60.0, spots=6, error_mm=10.0, seed=4, passes=(0, 1))
    chunks = _run(preset, probe, 2)
    assert len(probe.readings) == 12
    t = np.concatenate([c.t_ns for c in chunks]) + 1000
    depth = np.concatenate([c.depth_mm for c in chunks])
    along = np.concatenate([c.along_m for c in chunks])
    pidx = np.concatenate([c.pass_index for c in chunks])
    want = np.linspace(0.15, 0.85, 6) * 60.0
    errors = []
    for k, (tr, measured, true) in enumerate(probe.readings):
        i = int(np.searchsorted(t, tr))
        assert t[i] == tr
        assert true == depth[i] > 0.0  # the simulator's own depth at that moment
        assert pidx[i] == k // 6 and 0.0 <= along[i] - want[k % 6] < 0.5
        errors.append(measured - true)
    e = np.array(errors)
    # a measurement, not the truth: every reading off by up to the probe's error, not all by the same
    assert np.all(np.abs(e) <= 10.0) and np.std(e) > 1.0
    text = probe.csv_text().splitlines()
    assert text[1] == "t_ns,depth_mm" and len(text) == 14
    assert text[2] == f"{probe.readings[0][0]},{round(probe.readings[0][1])}"


def test_the_same_seed_reads_the_same_and_no_error_reads_the_truth(preset) -> None:  # type: ignore[no-untyped-def]
    a, b = DepthProbe(60.0, spots=4, seed=4), DepthProbe(60.0, spots=4, seed=4)
    _run(preset, a, 1)
    _run(preset, b, 1)
    assert a.readings == b.readings
    exact = DepthProbe(60.0, spots=4, error_mm=0.0, seed=4)
    _run(preset, exact, 1)
    assert all(m == t for _t, m, t in exact.readings)
