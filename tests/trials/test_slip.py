"""tlog's slip against the simulator's own truth on a short field (a held-out seed)."""

from __future__ import annotations

import numpy as np

from fieldsim import FieldSpec, SimSpec
from trials.slip import run_slip, with_rear_radius


def test_a_radius_8_pct_wrong_is_corrected_on_the_headlands_and_slip_then_holds(preset) -> None:  # type: ignore[no-untyped-def]
    """Configured 8 % above the simulator's own tyre (which tlog never reads),
    the rear radius is found on the headlands (raised, straight, steady) to
    within 0.3 %, by the live tracker (the controller's), already on the
    lead-in before the first pass (raised, straight, steady: a headland);
    and each pass has its mean rear slip within one slip point of the truth
    (with the wrong radius kept it reads about 7 points high)."""
    spec = SimSpec(seed=23, field=FieldSpec(passes=3, length_m=20.0))
    r_true = spec.tyres.rear_rolling_radius_mm
    run = run_slip(with_rear_radius(preset, 1.08 * r_true), spec)
    assert run.source == "ground"
    assert len(run.radius_after_mm) >= 2
    assert abs(run.radius_after_mm[-1] / r_true - 1.0) < 0.003
    assert len(run.pass_radius_mm) == len(run.pass_tlog) == 3
    err = np.abs(np.subtract(run.pass_tlog, run.pass_truth))
    # the radius each pass's steady work started on: the found one, from the first pass on
    assert all(abs(r / r_true - 1.0) < 0.003 for r in run.pass_radius_mm), (run.pass_radius_mm, r_true)
    assert (err < 0.01).all(), err
    kept = run_slip(with_rear_radius(preset, 1.08 * r_true), spec, calibrate=False)
    assert (np.subtract(kept.pass_tlog, kept.pass_truth) > 0.04).all()  # the wrong radius kept: slip reads high
