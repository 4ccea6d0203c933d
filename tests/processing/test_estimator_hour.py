"""The depth wheel's plausibility test against the estimator's own
uncertainty over a clean simulated hour: never a false trip. Its own file so
that the test command's two workers can run it beside the other estimator tests."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from fieldsim import FieldSpec, HitchSpec, SimSpec
from processing.kinematics import alpha_for_depth_deg


def _trips(events) -> list:  # type: ignore[no-untyped-def]
    return [e for e in events if e.kind == "fault_raised" and e.channel == "AID_PLAUSIBILITY"]


@pytest.mark.slow
def test_no_false_plausibility_trip_in_a_clean_simulated_hour(preset) -> None:  # type: ignore[no-untyped-def]
    """An hour in work on the moderate field (twelve 420 m passes), closed
    through the tracking law: the depth wheel is never taken for implausible."""
    from trials.closedloop import fast_config, run

    cfg = fast_config(replace(preset, control=replace(preset.control, law="tracking")))
    hitch = HitchSpec(mode="tlog", dial=alpha_for_depth_deg(cfg.control.set_depth_mm, cfg.fit))
    spec = SimSpec(seed=41, field=FieldSpec(passes=12, length_m=420.0, variation="moderate"), hitch=hitch)
    trips, worked_s, commands = 0, 0.0, 0
    for step in run(cfg, spec, True, derived=False):
        tr = step.truth
        if tr.t_ns.size > 1:
            dt_s = float(tr.t_ns[1] - tr.t_ns[0]) / 1e9
            worked_s += float(np.count_nonzero((tr.pass_index >= 0) & tr.lowered_cmd)) * dt_s
        trips += len(_trips(step.outputs.events))
        commands += len(step.outputs.commands)
    assert worked_s >= 3600.0, worked_s
    assert commands > 300_000  # the law stepped through all of it (10 ms steps)
    assert trips == 0
