"""Force resolution over the three links, and weight transfer to the axles.

Forces in kN, lengths in mm, angles in degrees. Sign convention: a link force
is positive in tension (pulling the tractor backwards); a top link pushing
forwards reads negative. Components act on the tractor: x rearwards, y
downwards.

Weight transfer, two ways (``weight_transfer`` in the configuration):

- ``free-body`` (the default): the moment r x F of every link force about
  the rear tyre contact, from the attachment coordinates (h above the
  ground, l behind the contact). A force (Fx, Fy) at (l, h) lifts the front
  by h Fx + l Fy, so dZF = -sum(h_i Fx_i + l_i Fy_i) / Lwb, every link alike.
- ``published``: the study's Eq 3.12, kept to reproduce its figures. Its
  top-link terms have the opposite sense to the other links': with the
  link in compression it unloads the front axle where the free body loads it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Generic, Literal

from processing._num import N, cos_deg, sin_deg, tan_deg
from processing.kinematics import MF8480, LinkageFit, linkage_angles_deg


@dataclass(frozen=True)
class LinkForces(Generic[N]):
    """Horizontal (x, backwards) and vertical (y, downwards) components per link, kN."""

    fx1_kn: N
    fy1_kn: N
    fx2_kn: N
    fy2_kn: N
    fx3_kn: N
    fy3_kn: N

    @property
    def fx_kn(self) -> N:
        """Draught: total horizontal force."""
        return self.fx1_kn + self.fx2_kn + self.fx3_kn

    @property
    def fy_kn(self) -> N:
        """Total vertical force."""
        return self.fy1_kn + self.fy2_kn + self.fy3_kn


@dataclass(frozen=True)
class TractorGeometry:
    """Linkage attachment heights h and horizontal distances l from the rear
    tyre contact, and the wheelbase, all mm (MF 8480 by default)."""

    h1_mm: float = 1224.0
    h2_mm: float = 601.0
    h3_mm: float = 1334.0
    l1_mm: float = 448.0
    l2_mm: float = 217.0
    l3_mm: float = 608.0
    wheelbase_mm: float = 3071.31


MF8480_GEOMETRY = TractorGeometry()

WeightTransfer = Literal["free-body", "published"]
WEIGHT_TRANSFER_METHODS: tuple[str, ...] = ("free-body", "published")


def resolve_forces(
    ftl_kn: N,
    llp_kn: N,
    rlp_kn: N,
    llr_kn: N,
    rlr_kn: N,
    alpha_deg: N,
    fit: LinkageFit = MF8480,
    lift_rod_lean_deg: float = 0.0,
) -> LinkForces[N]:
    """Resolve the measured link forces into horizontal and vertical components.

    ``ftl_kn`` top link, ``llp_kn``/``rlp_kn`` lower-link pins (they measure
    the horizontal component), ``llr_kn``/``rlr_kn`` lift rods, which lean
    ``lift_rod_lean_deg`` out of the longitudinal plane.
    """
    beta, _gamma, theta = linkage_angles_deg(alpha_deg, fit)
    fx2 = llp_kn + rlp_kn
    flr = (llr_kn + rlr_kn) * cos_deg(lift_rod_lean_deg)
    ab = alpha_deg + beta
    return LinkForces(
        fx1_kn=ftl_kn * cos_deg(theta),
        fy1_kn=ftl_kn * sin_deg(theta),
        fx2_kn=fx2,
        fy2_kn=fx2 * tan_deg(alpha_deg),
        fx3_kn=flr * cos_deg(ab),
        fy3_kn=flr * sin_deg(ab),
    )


def lift_arm_corrected_h3_l3_mm(gamma_deg: N, geometry: TractorGeometry) -> tuple[N, N]:
    """The published correction of the lift-rod attachment for the lift-arm angle.

    As published, gamma (in degrees) is multiplied by cos/sin 355 deg and
    subtracted from h3 and l3. Kept in this one function so that a measured
    lift-arm geometry can replace it.
    """
    c355 = cos_deg(355.0)
    s355 = sin_deg(355.0)
    return (geometry.h3_mm - gamma_deg * c355, geometry.l3_mm - gamma_deg * s355)


def link_moment_kn_mm(forces: LinkForces[N], geometry: TractorGeometry = MF8480_GEOMETRY) -> N:
    """Moment of the link forces on the tractor about the rear tyre contact
    (kN mm), positive when it lifts the front: sum of h_i Fx_i + l_i Fy_i."""
    g = geometry
    return (
        g.h1_mm * forces.fx1_kn
        + g.l1_mm * forces.fy1_kn
        + g.h2_mm * forces.fx2_kn
        + g.l2_mm * forces.fy2_kn
        + g.h3_mm * forces.fx3_kn
        + g.l3_mm * forces.fy3_kn
    )


def free_body_weight_transfer_kn(forces: LinkForces[N], geometry: TractorGeometry = MF8480_GEOMETRY) -> tuple[N, N]:
    """Load change on the front and rear axle (dZF, dZR), kN, from the moments
    r x F of every link force about the rear tyre contact; dZF + dZR = Fy."""
    dzf = -link_moment_kn_mm(forces, geometry) / geometry.wheelbase_mm
    return dzf, forces.fy_kn - dzf


def published_weight_transfer_kn(
    forces: LinkForces[N], alpha_deg: N, geometry: TractorGeometry = MF8480_GEOMETRY, fit: LinkageFit = MF8480
) -> tuple[N, N]:
    """The study's Eq 3.12 (dZF, dZR), kN, with its lift-arm correction of
    h3 and l3; dZF + dZR = Fy by construction."""
    _beta, gamma, _theta = linkage_angles_deg(alpha_deg, fit)
    h3, l3 = lift_arm_corrected_h3_l3_mm(gamma, geometry)
    g = geometry
    dzf = (
        forces.fx1_kn * g.h1_mm
        - forces.fx2_kn * g.h2_mm
        - forces.fx3_kn * h3
        + forces.fy1_kn * g.l1_mm
        - forces.fy2_kn * g.l2_mm
        - forces.fy3_kn * l3
    ) / g.wheelbase_mm
    dzr = forces.fy_kn - dzf
    return dzf, dzr


def weight_transfer_kn(
    forces: LinkForces[N],
    alpha_deg: N,
    geometry: TractorGeometry = MF8480_GEOMETRY,
    fit: LinkageFit = MF8480,
    method: str = "free-body",
) -> tuple[N, N]:
    """Load change on the front and rear axle (dZF, dZR), kN, by ``method``
    (``free-body`` or ``published``). dZF + dZR = Fy either way."""
    if method == "published":
        return published_weight_transfer_kn(forces, alpha_deg, geometry, fit)
    if method == "free-body":
        return free_body_weight_transfer_kn(forces, geometry)
    raise ValueError(f"unknown weight transfer {method!r} (use {' or '.join(WEIGHT_TRANSFER_METHODS)})")
