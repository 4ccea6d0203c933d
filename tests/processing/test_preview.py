"""The preview reads the tractor's own sensors alone: on a ground it never
sees, only the pitch a rigid tractor would have on it, it predicts the tine's
depth change ahead; and it imports no field model."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest

from processing.controller.preview import Preview, PreviewGeometry

#: a long file: the test command starts it first (tests/conftest.py)
pytestmark = pytest.mark.slow


def _ground_mm(x_m: np.ndarray) -> np.ndarray:
    return 40.0 * np.sin(2 * math.pi * x_m / 15.0) + 15.0 * np.sin(2 * math.pi * x_m / 9.0)


def test_the_preview_predicts_the_tines_ground_from_pitch_and_distance_alone() -> None:
    g = PreviewGeometry()
    pv = Preview(g)
    v, dt = 1.39, 0.01
    got, want = [], []
    for k in range(3000):
        x_f = (k + 1) * v * dt  # the front wheel; the rear a wheelbase behind
        z_f, z_r = _ground_mm(np.array([x_f, x_f - g.wheelbase_m]))
        pitch = math.degrees(math.asin((z_f - z_r) / (g.wheelbase_m * 1000.0)))
        got.append(pv.step(v, pitch))
        # the truth lead_s ahead: the tine's ground against the line through the wheels then
        xa = x_f + v * g.lead_s
        zf, zr, zt = _ground_mm(np.array([xa, xa - g.wheelbase_m, xa - g.front_to_tine_m]))
        want.append(zt - (zr + (zr - zf) / g.wheelbase_m * (g.tine_behind_mid_m - 0.5 * g.wheelbase_m)))
    a, b = np.array(got[1500:]), np.array(want[1500:])
    b = b - b.mean()
    # the rebuild's damped start and today's slope cost the rest: measured 0.52, a regression slope of 0.41 and
    # an error of 13.8 mm rms against the 15.6 mm it predicts (it predicts better than nothing, little more)
    assert np.corrcoef(a, b)[0, 1] > 0.45
    assert 0.3 < float(np.polyfit(b, a, 1)[0]) < 1.2
    assert float(np.std(a - b)) < float(np.std(b))
    # without pitch there is nothing to preview
    flat = Preview(g)
    assert max(abs(flat.step(v, 0.0)) for _ in range(2000)) < 1e-9


def test_the_controller_imports_no_field_model() -> None:
    code = "import sys, processing.controller; print(any(m.startswith('fieldsim') for m in sys.modules))"
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert r.stdout.strip() == "False"


def test_the_controllers_preview_runs_with_the_simulators_field_hidden(tmp_path) -> None:  # type: ignore[no-untyped-def]
    """The sensors' blocks of a simulated pass, saved; a fresh process in
    which the simulator cannot be imported runs the controller with the
    preview on over them: it acts on what the axle heights, pitch and
    distance say, and nothing else is there to read."""
    import pickle
    from dataclasses import replace

    from fieldsim import FieldSpec, HitchSpec, SimSpec
    from processing.config import load_preset
    from processing.kinematics import alpha_for_depth_deg
    from trials.closedloop import run

    cfg = load_preset("mf8480")
    cfg = replace(cfg, control=replace(cfg.control, law="tracking", preview_gain=1.0))
    hitch = HitchSpec(mode="position", dial=alpha_for_depth_deg(400.0, cfg.fit))
    spec = SimSpec(seed=3, field=FieldSpec(passes=1, length_m=80.0), hitch=hitch)
    blocks, travelled = [], 0.0
    for step_ in run(cfg, spec, False):
        blocks += step_.blocks
        travelled += float(np.sum(step_.truth.speed_m_s)) * 1e-3  # the simulator's own distance (1 kHz truth)
    (tmp_path / "blocks.pkl").write_bytes(pickle.dumps((cfg, blocks)))
    code = f"""
import sys, pickle
sys.modules["fieldsim"] = None  # the simulator and its field: not importable here
from processing.controller import ControllerCore
from processing.controller import preview
cfg, blocks = pickle.loads(open({str(tmp_path / "blocks.pkl")!r}, "rb").read())
core = ControllerCore(cfg, derived=False)
got = []
orig = core.preview.step
def step(v, pitch):
    r = orig(v, pitch)
    got.append(r)
    return r
core.preview.step = step
for b in sorted(blocks, key=lambda b: (b.t0_ns, b.chain == "pots")):
    core.feed(b)
print(len(got), sum(1 for g in got if g != 0.0), repr(sum(abs(g) for g in got)), repr(core.preview.distance_m))
"""
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    n, acting, total, distance_m = r.stdout.split()
    assert int(n) > 3000  # stepped at every control step of the pass
    assert int(acting) > 0.7 * int(n)  # predicted a depth change over most of it (76 %: out of work it rebuilds afresh)
    # the same blocks where the simulator is importable: the same predictions, bit for bit
    from processing.controller import ControllerCore

    core = ControllerCore(cfg, derived=False)
    got: list[float] = []
    orig = core.preview.step

    def step(v: float, pitch: float) -> float:
        got.append(orig(v, pitch))
        return got[-1]

    core.preview.step = step  # type: ignore[method-assign]
    for b in sorted(blocks, key=lambda b: (b.t0_ns, b.chain == "pots")):
        core.feed(b)
    assert (len(got), float(total), float(distance_m)) == (int(n), sum(abs(g) for g in got), core.preview.distance_m)
    # the distance is the ground speed's: the simulator's own distance travelled over the same time, within 1 %
    assert float(distance_m) == pytest.approx(travelled, rel=0.01)
