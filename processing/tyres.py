"""Tyres as springs: deflection from load change, and the rolling radius.

A loaded tyre's rolling radius (the one that relates wheel speed to travel,
r = V / omega at zero slip) lies between its free and its static loaded
radius: the tread does not shorten in the contact patch as the carcass
deflects, so the rolling radius changes by only a fraction of the extra
deflection. For a radial tractor tyre that fraction is about a third (the
carcass of a bias-ply tyre gives a larger one):

    r_roll = r_roll,static - factor * delta_deflection,   factor ~ 1/3

with ``factor`` a configuration value (``tractor.rolling_radius_factor``).
"""

from __future__ import annotations

from processing._num import N

#: rolling radius change per mm of deflection for a radial tractor tyre
RADIAL_ROLLING_FACTOR = 1.0 / 3.0


def tyre_deflection_mm(dz_kn: N, stiffness_n_mm: float, tyres: int = 2) -> N:
    """Extra deflection of each tyre (mm) when its axle's load changes by
    ``dz_kn`` (kN, positive = more load), shared over ``tyres`` tyres."""
    return dz_kn * 1000.0 / (tyres * stiffness_n_mm)


def dynamic_radius_mm(
    static_radius_mm: float,
    dz_kn: N,
    stiffness_n_mm: float,
    tyres: int = 2,
    factor: float = RADIAL_ROLLING_FACTOR,
) -> N:
    """Rolling radius under load (mm): the static one less ``factor`` of the
    extra deflection the load change ``dz_kn`` causes."""
    return static_radius_mm - factor * tyre_deflection_mm(dz_kn, stiffness_n_mm, tyres)
