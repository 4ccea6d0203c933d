"""Fail-safe after a fault clears: on the simulated field, every injected fault
kind, alone and overlapping, at several times in a pass, never drives the
implement deeper than the same run without faults does (issue 18: a lifted
depth wheel's readings left in the smoothing window once drove the tine
125 mm past the set depth)."""

from __future__ import annotations

import numpy as np
import pytest

from fieldsim import FAULT_KINDS, Fault, FieldSpec, HitchSpec, SimSpec
from processing.control import band_mm
from processing.kinematics import alpha_for_depth_deg
from trials.closedloop import fast_config, run

END_S = 110.0
#: each kind alone, then overlapping ones; depth_wheel_lift at three times of the pass
FAULTS = (
    *(Fault(kind, 15.0 + 12.0 * i, 4.0) for i, kind in enumerate(FAULT_KINDS)),  # type: ignore[arg-type]
    Fault("depth_wheel_lift", 80.0, 4.0),
    Fault("pin_open", 81.0, 3.0),
    Fault("pot_stuck", 94.0, 5.0),
    Fault("depth_wheel_lift", 95.0, 2.0),
    Fault("encoder_dropout", 95.0, 6.0),
)
AFTER_S = 6.0  #: how long after a fault clears its consequences are looked for
#: how far the soil may move the tine while the law holds a command: up to 20 mm seen on this field
#: after the overlapping faults at 94-101 s, where the law holds 7 s and then flushes its windows
#: (the defect this guards against went 105-125 mm past the band)
HELD_DRIFT_MM = 25.0


def _tillage(d: np.ndarray) -> np.ndarray:
    """100 ms means of a 1 kHz true depth: a single sample's tine chatter is not tillage depth."""
    k = d.size // 100
    return d[: k * 100].reshape(k, 100).mean(axis=1)


def _true_depth(config, faults: tuple[Fault, ...]) -> tuple[np.ndarray, np.ndarray]:  # type: ignore[no-untyped-def]
    dial = alpha_for_depth_deg(config.control.set_depth_mm, config.fit)
    hitch = HitchSpec(mode="tlog", dial=dial)
    spec = SimSpec(seed=5, field=FieldSpec(passes=2, length_m=200.0), faults=faults, hitch=hitch)
    t, d = [], []
    # the closed loop's larger blocks (the same loop: its true depth here within 0.01 mm of the appliance's
    # block sizes', at an eighth of the time)
    for step in run(fast_config(config), spec, True, until=lambda tr: tr.t_ns[-1] >= END_S * 1e9, derived=False):
        t.append(step.truth.t_ns)
        d.append(step.truth.depth_mm)
    return _tillage(np.concatenate(t) / 1e9), _tillage(np.concatenate(d))


@pytest.fixture(scope="module")
def runs(preset):  # type: ignore[no-untyped-def]
    assert {f.kind for f in FAULTS} == set(FAULT_KINDS)
    t, clean = _true_depth(preset, ())
    t_f, faulty = _true_depth(preset, FAULTS)
    assert t.size == t_f.size
    return t, clean, faulty


def test_no_fault_drives_the_tine_past_the_deepest_point_of_the_clean_run(runs) -> None:  # type: ignore[no-untyped-def]
    t, clean, faulty = runs
    assert faulty.max() <= clean.max() + 20.0, f"{faulty.max():.0f} mm at {t[np.argmax(faulty)]:.1f} s"


@pytest.mark.parametrize("fault", FAULTS, ids=lambda f: f"{f.kind}@{f.start_s:g}")
def test_no_fault_takes_the_depth_beyond_the_band(preset, runs, fault: Fault) -> None:  # type: ignore[no-untyped-def]
    """Beyond the band's deep edge, the run with faults goes no further than the
    clean run does over the same time, but for the drift of a held command:
    the law holds through a fault and the flush of its windows (3.5 s after a
    stuck linkage pot, the feed-forward's window), and the simulated soil moves
    the tine meanwhile. Acting on the lifted wheel's readings went 105 mm past it."""
    t, clean, faulty = runs
    _, deep = band_mm(preset.control.work_mode, preset.control.set_depth_mm)
    w = (t >= fault.start_s) & (t < fault.start_s + fault.duration_s + AFTER_S)
    past_clean = max(0.0, float(clean[w].max()) - deep)
    past_faulty = max(0.0, float(faulty[w].max()) - deep)
    assert past_faulty <= past_clean + HELD_DRIFT_MM, f"{past_faulty:.0f} mm past the band, clean {past_clean:.0f} mm"
