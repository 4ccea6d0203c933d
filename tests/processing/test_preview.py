"""The preview reads the tractor's own sensors alone: on a ground it never
sees, only the pitch a rigid tractor would have on it, it predicts the tine's
depth change ahead; and it imports no field model."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np

from processing.controller.preview import Preview, PreviewGeometry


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
    assert np.corrcoef(a, b)[0, 1] > 0.4  # the rebuild's damped start and today's slope cost the rest
    # without pitch there is nothing to preview
    flat = Preview(g)
    assert max(abs(flat.step(v, 0.0)) for _ in range(2000)) < 1e-9


def test_the_controller_imports_no_field_model() -> None:
    code = "import sys, processing.controller; print(any(m.startswith('fieldsim') for m in sys.modules))"
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert r.stdout.strip() == "False"
