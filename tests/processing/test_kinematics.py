"""The fitted kinematics against the study's 2-D linkage model (Table 2)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from processing.kinematics import alpha_for_depth_deg, linkage_angles_deg, quasi_static_depth_mm

# reference/kinematics_table2.csv: ball height, IID, alpha, beta, gamma, theta
TABLE2 = [
    (200, 562, 22.76, 56.82, 24.26, 25.16),
    (250, 512, 19.75, 59.86, 19.39, 21.34),
    (300, 462, 16.8, 62.77, 14.7, 17.62),
    (350, 412, 13.89, 65.56, 10.14, 13.97),
    (400, 362, 11.01, 68.27, 5.66, 10.37),
    (450, 312, 8.17, 70.89, 1.24, 6.81),
    (500, 262, 5.34, 73.45, -3.15, 3.28),
    (550, 212, 2.53, 75.94, -7.53, -0.25),
    (600, 162, -0.28, 78.38, -11.92, -3.77),
    (650, 112, -3.09, 80.76, -16.36, -7.31),
    (700, 62, -5.9, 83.09, -20.86, -10.88),
    (750, 12, -8.73, 85.37, -25.45, -14.49),
    (800, -38, -11.58, 87.59, -30.16, -18.16),
    (850, -88, -14.47, 89.76, -35.03, -21.9),
    (900, -138, -17.38, 91.86, -40.1, -25.74),
    (950, -188, -20.35, 93.8, -45.42, -29.7),
    (1000, -238, -23.37, 95.8, -51.08, -33.8),
]


@pytest.mark.parametrize(("ball", "iid", "alpha", "beta", "gamma", "theta"), TABLE2)
def test_fit_reproduces_table2(ball: float, iid: float, alpha: float, beta: float, gamma: float, theta: float) -> None:
    b, g, t = linkage_angles_deg(alpha)
    assert abs(b - beta) <= 0.2
    assert abs(g - gamma) <= 1.5
    assert abs(t - theta) <= 0.5
    assert abs(quasi_static_depth_mm(alpha) - iid) <= 4.0


def test_table2_matches_the_shared_reference(shared_dir) -> None:  # type: ignore[no-untyped-def]
    rows = np.loadtxt(shared_dir / "reference" / "kinematics_table2.csv", delimiter=",", skiprows=1)
    assert np.allclose(rows, np.array(TABLE2, dtype=float))


def test_vectorised_equals_scalar() -> None:
    alphas = np.linspace(-22, 25, 101)
    b, g, t = linkage_angles_deg(alphas)
    iid = quasi_static_depth_mm(alphas)
    for i, a in enumerate(alphas):
        bs, gs, ts = linkage_angles_deg(float(a))
        assert isinstance(bs, float)
        assert (bs, gs, ts) == pytest.approx((b[i], g[i], t[i]), abs=1e-12)
        assert quasi_static_depth_mm(float(a)) == pytest.approx(iid[i], abs=1e-12)


@given(st.floats(min_value=-200.0, max_value=600.0))
def test_alpha_for_depth_inverts_iid(depth: float) -> None:
    assert quasi_static_depth_mm(alpha_for_depth_deg(depth)) == pytest.approx(depth, abs=1e-9)
