"""Slip benchmarks: tlog's rear slip (edge-timed wheel speeds, the rolling
radius calibrated on the headlands) against the simulator's own truth.

    .venv/bin/python benchmarks/slip.py [--json] [--quick]

Held-out seeds (31, 32: not used in writing or tuning), 4 passes of 60 m
(--quick: one seed, 3 passes of 20 m, and no stored-calibration session), the tractor's own position hitch.
The simulator's tyres are its own (a 710/70R42 rolling at 969 mm); tlog is
configured with that radius ("right") or 8 % above it ("wrong"). The radius
is calibrated by the controller's own live tracker
(processing.rolling.RadiusTracker) and applied from the block it changes on,
as in ``tlog record``.

Figures (rear slip, slip points = percent):
- pass_mean_err_right_pts: the largest |tlog - truth| of a pass's mean slip
  over its steady work, radius right. Target <= 0.5.
- pass_mean_err_wrong_pts: the same, radius 8 % wrong, over the passes after
  three headlands (the lead-in counts as the first). Target <= 1.
- display_rms_pts: the displayed (2 s M/T) slip's RMS error to the truth's
  slip over the same 2 s, steady work, radius right. Target <= 1.
- radius_err_after_3_pct: the calibrated radius's error after three headlands,
  radius 8 % wrong at the start. For information.
- pass_mean_err_stored_pts: the largest pass-mean error, every pass (the
  first included), of a session that starts from the calibration the
  previous one stored (seed 32 after 31's "wrong" session; not run with
  --quick, whose row then reads NaN). A single headland does not replace a stored calibration
  (processing.rolling.blend). Target <= 0.5, as with the radius right.
"""

from __future__ import annotations

import numpy as np
from _common import parse, report

from fieldsim import FieldSpec, SimSpec
from processing.config import load_preset
from trials.slip import run_slip, stored_from, with_rear_radius


def main() -> None:
    args = parse(__doc__ or "")
    cfg = load_preset("mf8480")
    seeds, passes, length = ((31,), 3, 20.0) if args.quick else ((31, 32), 4, 60.0)
    right, wrong, disp, rad, stored = [], [], [], [], []
    last = None
    for seed in seeds:
        spec = SimSpec(seed=seed, field=FieldSpec(passes=passes, length_m=length))
        r_true = spec.tyres.rear_rolling_radius_mm
        a = run_slip(with_rear_radius(cfg, r_true), spec)
        right.append(np.max(np.abs(np.subtract(a.pass_tlog, a.pass_truth))))
        disp.append(a.display_rms())
        b = run_slip(with_rear_radius(cfg, 1.08 * r_true), spec)
        after = slice(min(2, len(b.pass_tlog) - 1), None)  # passes after the third headland (lead-in, 2 turns)
        wrong.append(np.max(np.abs(np.subtract(b.pass_tlog, b.pass_truth)[after])))
        k = min(2, len(b.radius_after_mm) - 1)
        rad.append(abs(b.radius_after_mm[k] / r_true - 1.0))
        prev = last
        if prev is not None:  # the session after the previous one, from what that one stored
            c = run_slip(stored_from(cfg, prev), spec)
            stored.append(np.max(np.abs(np.subtract(c.pass_tlog, c.pass_truth))))
        last = b.final
    rows = [
        ("pass_mean_err_right_pts", 100 * max(right), "<= 0.5", "ok" if 100 * max(right) <= 0.5 else "MISS"),
        ("pass_mean_err_wrong_pts", 100 * max(wrong), "<= 1", "ok" if 100 * max(wrong) <= 1.0 else "MISS"),
        ("display_rms_pts", 100 * max(disp), "<= 1", "ok" if 100 * max(disp) <= 1.0 else "MISS"),
        ("radius_err_after_3_pct", 100 * max(rad), "info", ""),
    ]
    worst_stored = 100 * max(stored) if stored else float("nan")
    rows.append(("pass_mean_err_stored_pts", worst_stored, "<= 0.5",
                 "ok" if worst_stored <= 0.5 else ("MISS" if stored else "not run")))  # fmt: skip
    report("Slip against the simulator's truth (held-out seeds)", rows, args.json)


if __name__ == "__main__":
    main()
