"""Linkage kinematics from the lower-link angle alpha (degrees).

Polynomials fitted to the 2-D linkage model of the MF 8480
(reference/kinematics_table2.csv); a configuration may carry its own fit.
"""

from __future__ import annotations

from dataclasses import dataclass

from processing._num import N, polyval
from processing.calibration import poly_inverse


@dataclass(frozen=True)
class LinkageFit:
    """Ascending polynomial coefficients in alpha (deg) for each linkage quantity."""

    beta_deg: tuple[float, ...] = (78.17011829, -0.85132316, -0.00392890)
    gamma_deg: tuple[float, ...] = (-11.98664105, 1.61165350)
    theta_deg: tuple[float, ...] = (-3.60124377, 1.27119507)
    iid_mm: tuple[float, ...] = (167.04351825, 17.49792047)
    alpha_min_deg: float = -25.0
    alpha_max_deg: float = 25.0


MF8480 = LinkageFit()


def linkage_angles_deg(alpha_deg: N, fit: LinkageFit = MF8480) -> tuple[N, N, N]:
    """beta (lower link to lift rod), gamma (lift arm to horizontal) and theta
    (top link to horizontal), all in degrees, from alpha in degrees."""
    return (
        polyval(fit.beta_deg, alpha_deg),
        polyval(fit.gamma_deg, alpha_deg),
        polyval(fit.theta_deg, alpha_deg),
    )


def quasi_static_depth_mm(alpha_deg: N, fit: LinkageFit = MF8480) -> N:
    """Quasi-static implement depth IID (mm, positive below the surface) from alpha."""
    return polyval(fit.iid_mm, alpha_deg)


def iid_slope_mm_deg(fit: LinkageFit = MF8480) -> float:
    """d IID / d alpha at alpha = 0, mm per degree (exact for the linear preset fit)."""
    return fit.iid_mm[1] if len(fit.iid_mm) > 1 else 0.0


def alpha_for_depth_deg(depth_mm: N, fit: LinkageFit = MF8480) -> N:
    """Inverse of IID(alpha): the lower-link angle (deg) that gives a depth."""
    return poly_inverse(fit.iid_mm, depth_mm, fit.alpha_min_deg, fit.alpha_max_deg)
