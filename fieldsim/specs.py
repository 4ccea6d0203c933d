"""What a simulated run depends on besides the tractor configuration.

The configuration supplies only instrument facts (the linkage geometry and
its fitted angles, attachment coordinates, sensor calibrations) and the
tractor's static facts (wheelbase, static loads and radii). Everything that
makes the field behave (soil, surface, tyres, hydraulics, the tractor's own
hitch control, the engine) is the simulator's own and lives here. Values
marked *fitted* come from ``scripts/fit_simulator.py``'s fit to figures the
study measured on its fit treatments (Appendix C: 1, 2, 4 and 6, through
:mod:`trials.validate`'s windows; refitted, 2 sweeps, after issue 24's hitch
and tine); the others are the study's figures or
stated assumptions (marked *assumed*).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Literal

import numpy as np

from processing._num import FloatArray

BASE_RATE_HZ = 1000
DT_S = 1.0 / BASE_RATE_HZ
DT_NS = 1_000_000
EARTH_RADIUS_M = 6_371_000.0

HitchMode = Literal["position", "draught", "mixed", "tlog"]
FieldVariation = Literal["none", "moderate", "strong"]
FIELD_VARIATIONS: tuple[str, ...] = ("none", "moderate", "strong")
FaultKind = Literal["pin_open", "pot_stuck", "depth_wheel_lift", "encoder_dropout", "gnss_loss"]
FAULT_KINDS: tuple[str, ...] = ("pin_open", "pot_stuck", "depth_wheel_lift", "encoder_dropout", "gnss_loss")


@dataclass(frozen=True)
class FieldSpec:
    """Field layout and driving."""

    passes: int = 12
    length_m: float = 200.0
    spacing_m: float = 3.3
    headland_m: float = 6.0
    lead_in_m: float = 8.0
    work_speed_m_s: float = 5.0 / 3.6
    turn_speed_m_s: float = 1.2
    origin_lat_deg: float = 52.0740
    origin_lon_deg: float = -0.6270
    origin_alt_m: float = 95.0
    antenna_height_m: float = 3.1
    slope_pct: float = 0.8
    #: brief lifts over obstacles: (pass index, distance along the pass m, length m)
    obstacles: tuple[tuple[int, float, float], ...] = ()
    #: stops at the headland after a pass, implement raised, engine idling (lunch): (pass index, seconds)
    stops: tuple[tuple[int, float], ...] = ()
    #: the field's large-scale variation (soil zones, a gradient, moisture, slopes): :data:`VARIATION`
    variation: FieldVariation = "moderate"


@dataclass(frozen=True)
class VariationSpec:
    """The field's large-scale variation, on top of the small-scale soil and surface.

    Soil zones: centres on a jittered grid ``zone_size_m`` apart, each its own
    resistance (relative std ``zone_std``) and moisture (volumetric %-points,
    std ``zone_moisture_std_pct``), blended over about 2.2 ``zone_boundary_m``
    where two meet. A gradient of resistance across the field in a random
    direction (relative change per 100 m). Moisture gathers downhill:
    ``moisture_per_m_pct`` %-points wetter per metre below the field's mean
    height (of the large-scale trend). The surface: a plane of ``tilt_pct``
    in a random direction and a broad rise or hollow of ``rise_m`` over
    ``rise_scale_m``, on top of FieldSpec.slope_pct and the undulations.
    All magnitudes assumed: within-field differences of cone index and
    draught between soil zones of 10-25 % are the usual order in the
    precision-agriculture literature; a few % of slope at most."""

    zone_size_m: float = 70.0
    zone_boundary_m: float = 8.0
    zone_std: float = 0.0
    gradient_per_100m: float = 0.0
    zone_moisture_std_pct: float = 0.0
    moisture_per_m_pct: float = 0.0
    tilt_pct: float = 0.0
    rise_m: float = 0.0
    rise_scale_m: float = 100.0

    @property
    def active(self) -> bool:
        return any(
            v != 0.0
            for v in (self.zone_std, self.gradient_per_100m, self.zone_moisture_std_pct, self.moisture_per_m_pct,
                      self.tilt_pct, self.rise_m)
        )  # fmt: skip


#: ``--field-variation``: none is the small-scale field alone (the field the study's 24 m plots
#: represent, each within one zone); moderate and strong the same zones and trends, stronger (assumed)
VARIATION: dict[str, VariationSpec] = {
    "none": VariationSpec(),
    "moderate": VariationSpec(
        zone_std=0.10, gradient_per_100m=0.05, zone_moisture_std_pct=2.0, moisture_per_m_pct=1.0,
        tilt_pct=1.0, rise_m=0.6,
    ),
    "strong": VariationSpec(
        zone_std=0.20, gradient_per_100m=0.10, zone_moisture_std_pct=4.0, moisture_per_m_pct=2.0,
        tilt_pct=2.0, rise_m=1.2,
    ),
}  # fmt: skip


#: 2026-06-01 06:00 UTC: the simulated receiver's clock at sim time 0 by default
UTC_EPOCH_NS = 1_780_293_600 * 1_000_000_000


@dataclass(frozen=True)
class SoilChange:
    """The soil changed in a known place (a second season: compaction, or loosening): its resistance
    times ``1 + gain`` within ``radius_m`` of (``east_m``, ``north_m``) from the field's origin."""

    east_m: float
    north_m: float
    radius_m: float
    gain: float

    @classmethod
    def parse(cls, text: str) -> SoilChange:
        """From ``EAST,NORTH,RADIUS,GAIN`` (m, m, m, fraction: ``100,10,15,0.3`` is 30 % more resistance)."""
        try:
            e, n, r, g = (float(x) for x in text.split(","))
        except ValueError:
            raise ValueError(f"a soil change is EAST_M,NORTH_M,RADIUS_M,GAIN, not {text!r}") from None
        if not r > 0 or not g > -1:
            raise ValueError(f"a soil change needs a radius above 0 and a gain above -1: {text!r}")
        return cls(e, n, r, g)


@dataclass(frozen=True)
class SoilSpec:
    """The simulated soil: draught from depth and speed, and the forces it makes.

    Draught D = draught_ref_kn k (d / ref_depth_mm)^depth_exponent (A + C S^2) /
    (A + C S0^2) (1 + fast) + chatter, with k the soil's resistance in space,
    S the ground speed (km/h) and S0 the work speed: the depth exponent is this
    soil's (the study's plots give 2.7-2.9), the speed term ASABE D497's for a
    narrow-point sub-soiler (A = 226, B = 0, C = 1.8)."""

    draught_ref_kn: float = 38.95  # fitted on treatment 4's Fx: draught at ref_depth_mm in the mean soil
    ref_depth_mm: float = 400.0
    depth_exponent: float = 2.914  # fitted on treatment 1's Fx
    asabe_a: float = 226.0
    asabe_c: float = 1.8
    smooth_std: float = 0.045
    patches_per_ha: float = 5.0
    patch_gain: float = 0.2
    patch_radius_m: float = 8.0
    #: the soil changed in known places (a second season of the same field: the same seed)
    changes: tuple[SoilChange, ...] = ()
    fast_std: float = 0.062  # fitted on treatment 4's Fx std: relative fluctuation (tine-soil failure)
    fast_tau_s: float = 0.12
    chatter_kn: float = 3.15  # fitted on treatment 1's Fx std: additive fluctuation (tine vibration), kN
    chatter_tau_s: float = 0.03
    chatter_depth_mm: float = 150.0  # chatter grows to chatter_kn by this depth
    #: the soil's vertical force on the tine (downward suction) per kN of draught
    vertical_ratio: float = 0.17
    #: centre of pressure of the soil force, as a fraction of the working depth above the tip. Assumed: half
    #: the depth (no figure the study measured fixes it; it was once fitted to the published dZF, which comes
    #: from Eq 3.12 and is no measurement)
    pressure_centre_fraction: float = 0.5
    implement_weight_kn: float = 9.0
    #: in work the depth wheel carries this much of the implement's weight
    depth_wheel_load_kn: float = 5.0
    #: the implement's centre of gravity ahead of the tine tip, mm
    cg_ahead_of_tip_mm: float = 300.0
    #: tine and linkage compliance: the tip rides this far shallower per kN of draught (the tine bends back)
    compliance_mm_kn: float = 2.185  # fitted on treatment 4's IID - AID
    #: and this far deeper per kN of vertical load the links carry (weight and suction less the depth wheel)
    vertical_compliance_mm_kn: float = 5.445  # fitted on treatment 1's IID - AID
    #: the tine's answer to the ground: it follows the tractor body's movements (the wheels' ground, pitch,
    #: sinkage, bounce) through the soil with this lag at 400 mm (scaled by depth). It follows the linkage
    #: rigidly: in Appendix E's step the implement and the lift arm moved over the same samples.
    follow_lag_s: float = 0.984  # fitted on treatment 4's AID spread
    rolling_resistance: float = 0.05  # at the reference moisture
    #: moisture: the reference soil's volumetric water content (the field's mean), % (assumed)
    ref_moisture_pct: float = 22.0
    #: cone index falls with water content, CI ~ theta^b (Busscher 1990's form; b assumed in its range)
    ci_moisture_exponent: float = -1.5
    #: draught follows the soil's strength, D ~ CI^q (assumed: wetter ground pulls easier, less than CI falls)
    draught_ci_exponent: float = 0.5
    #: Brixius (1987) mobility number of the tyres on the reference soil (ASABE D497.7: Bn ~ CI; assumed)
    mobility_number: float = 40.0
    #: the static rut of each axle's tyres on the reference soil, mm (assumed): deeper on softer ground
    front_sinkage_mm: float = 20.0
    rear_sinkage_mm: float = 30.0


@dataclass(frozen=True)
class SurfaceSpec:
    """Surface undulation amplitudes (mm) by wavelength band, and sensor roughness."""

    long_mm: float = 90.0
    mid_mm: float = 15.0
    short_mm: float = 32.53  # fitted on treatment 2's AID spread (position control)
    bounce_mm: float = 12.42  # fitted on treatment 2's IID spread (the body's own motion)
    #: power hop: the tyres' bounce grows with the pull (mm std per kN of draught)
    hop_mm_kn: float = 0.2554  # fitted on treatment 4's IID spread
    bounce_tau_s: float = 0.1
    depth_wheel_rough_mm: float = 4.0
    #: the axle-height swing arms ride on clods: their own roughness, mm std
    swing_arm_rough_mm: float = 3.0
    swing_arm_tau_s: float = 0.2


@dataclass(frozen=True)
class TyreSpec:
    """The simulated tyres (per tyre), their lag and the soil's rut under load.

    Their rolling radii are the simulator's own, never tlog's configured ones
    (which, as on a real tractor, may be wrong): the radius at which each tyre
    rolls at zero drawbar pull on this soil at its static load (ASABE S296's
    zero condition), from the tyre makers' rolling circumferences (ETRTO
    rolling circumference; e.g. the Michelin and Trelleborg agricultural data
    books): a 710/70R42 rolls about 6.09 m a revolution (r = 969 mm, the
    950-980 mm of the class), a 600/65R28 about 4.64 m (738 mm)."""

    front_rolling_radius_mm: float = 738.0
    rear_rolling_radius_mm: float = 969.0
    #: slip per unit of drawbar pull over the tractor's weight (assumed: about 11 % at the study's 37 kN)
    traction_slip_slope: float = 0.34
    #: the front axle's slip as a share of the rear's (assumed: the front wheels' lead ratio)
    front_slip_share: float = 0.85
    front_stiffness_n_mm: float = 600.0
    rear_stiffness_n_mm: float = 800.0
    #: rolling radius change per mm of deflection (radial tractor tyre, about 0.3)
    rolling_radius_factor: float = 0.30
    lag_s: float = 0.08
    front_rut_mm_kn: float = 0.05
    rear_rut_mm_kn: float = 0.08


@dataclass(frozen=True)
class HydraulicsSpec:
    """The linkage hydraulics and their position loop, the same for every
    hitch (the tractor's position, draught and mixed control and tlog's valve
    command all set a target angle for it).

    A target change takes effect after the dead time of its direction
    (Appendix E's step: 0.484 s lifting, 0.388 s lowering). The loop is an
    electronic hitch control's (Bosch EHC/EHR; Boe and Bergene, SAE 891835):
    the valve opens once the angle is more than ``deadband_mm`` (at the tine)
    from its target and closes once it is within ``deadband_mm -
    hysteresis_mm``; while it is open the hitch moves at ``gain_per_s`` times
    the error, at most ``lift_rate_mm_s`` lifting (Appendix E: 31.08 mm/s)
    and ``lower_rate_mm_s`` lowering in work; while it is closed the rams leak
    down (deeper) at ``leak_mm_min``. Entering work it drops at up to
    ``drop_rate_mm_s`` until it first reaches its target, and at the headland
    it lifts to transport at up to ``raise_rate_mm_s`` (both assumed)."""

    lift_delay_s: float = 0.484
    lower_delay_s: float = 0.388
    gain_per_s: float = 1.55
    lift_rate_mm_s: float = 31.0
    #: assumed: the study measures no lowering rate in work (the worksheet's 2.567 mm/s is the draught loop
    #: creeping back over the last 10 s of the file, DESIGN.md); the trials ran with both speeds at their maximum,
    #: and lowering in work is limited by the valve and the soil: taken of the order of lifting
    lower_rate_mm_s: float = 30.0
    drop_rate_mm_s: float = 200.0
    raise_rate_mm_s: float = 200.0
    raised_alpha_deg: float = -20.0
    #: assumed: the position loop's dead band, about 1 % of the 820 mm travel at the tine (-22 to 25 deg)
    deadband_mm: float = 8.0
    #: assumed: the valve closes this much inside the dead band it opened at
    hysteresis_mm: float = 6.0
    #: assumed: leak-down of the closed rams under the implement's load, mm/min
    leak_mm_min: float = 3.0


@dataclass(frozen=True)
class HitchSpec:
    """The tractor's own hitch control and its dial: each sets the target
    angle of the same position loop (:class:`HydraulicsSpec`).

    Position: the dial's angle. Draught: integral action on the lower-link
    pins' filtered draught (the target angle moves at ``draught_gain_deg_s``
    per unit of relative error outside ``deadband``). Mixed: the weighted sum
    of an EHC's mix control: the dial's angle less ``mix_gain_deg`` per unit
    of relative draught deviation from the pass's running mean (a tenth more
    draught lifts the tine ``0.1 mix_gain_deg`` degrees)."""

    mode: HitchMode = "position"
    #: position and mixed: lower-link angle (deg); draught: lower-link pin draught (kN)
    dial: float = 13.0
    draught_filter_s: float = 0.3
    #: draught control: the target angle moves this fast (deg/s) per unit of relative draught error
    draught_gain_deg_s: float = 5.737  # fitted on treatment 1's AID spread
    deadband: float = 0.03  # assumed: relative draught error ignored
    #: mixed control: the angle answers relative draught deviations from their running mean (deg per unit)
    #: fitted on treatment 6's IID spread (the linkage's own movement): sweep 1's 19.03. Its running mean now
    #: starts once the drop into work is done, and the spread answers it little (35.1 mm at 19, 36.0 at 35,
    #: against the study's 56.0): taken as it was fitted, a tenth more draught asks 1.9 deg (33 mm) of lift
    mix_gain_deg: float = 19.03
    mix_window_s: float = 20.0


@dataclass(frozen=True)
class EngineSpec:
    """The simulated engine and driveline; fuel by ASABE D497.7's part-load
    specific fuel consumption at reduced engine speed."""

    rated_kw: float = 267.0  # 236 kW at 1500 rpm is 88.4 % of the maximum
    rated_rpm: float = 2100.0
    work_rpm: float = 1500.0
    driveline_efficiency: float = 0.85
    auxiliary_kw: float = 6.0


@dataclass(frozen=True)
class Fault:
    """An injected fault: ``kind`` from ``start_s`` for ``duration_s`` (sim time)."""

    kind: FaultKind
    start_s: float
    duration_s: float

    def active(self, t_s: FloatArray) -> np.ndarray:
        return (t_s >= self.start_s) & (t_s < self.start_s + self.duration_s)


@dataclass(frozen=True)
class SimSpec:
    """Everything a run depends on besides the tractor configuration."""

    seed: int = 1
    field: FieldSpec = FieldSpec()
    soil: SoilSpec = SoilSpec()
    surface: SurfaceSpec = SurfaceSpec()
    tyres: TyreSpec = TyreSpec()
    hydraulics: HydraulicsSpec = HydraulicsSpec()
    hitch: HitchSpec = HitchSpec()
    engine: EngineSpec = EngineSpec()
    faults: tuple[Fault, ...] = ()
    #: the simulated receiver's UTC clock at sim time 0, ns (a second season: a later start)
    start_utc_ns: int = UTC_EPOCH_NS


def with_hitch(spec: SimSpec, mode: HitchMode, dial: float) -> SimSpec:
    """The same run with another hitch control and dial."""
    return replace(spec, hitch=replace(spec.hitch, mode=mode, dial=dial))
