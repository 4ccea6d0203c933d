"""Tyres as springs: deflection from load change, dynamic loaded radius."""

from __future__ import annotations

from processing._num import N


def tyre_deflection_mm(dz_kn: N, stiffness_n_mm: float, tyres: int = 2) -> N:
    """Extra deflection of each tyre (mm) when its axle's load changes by
    ``dz_kn`` (kN, positive = more load), shared over ``tyres`` tyres."""
    return dz_kn * 1000.0 / (tyres * stiffness_n_mm)


def dynamic_radius_mm(static_radius_mm: float, dz_kn: N, stiffness_n_mm: float, tyres: int = 2) -> N:
    """Dynamic loaded radius (mm): the static loaded radius less the extra deflection."""
    return static_radius_mm - tyre_deflection_mm(dz_kn, stiffness_n_mm, tyres)
