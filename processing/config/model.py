"""A configuration's model: the channels, chains and work modes, the frozen
dataclasses of a tractor, implement, sensor set and valve, and the plain
(JSON) form and digest of a whole configuration. Loading and validation are
in :mod:`processing.config.load`."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from dataclasses import dataclass, field
from typing import Any, Literal

from processing.calibration import (
    Calibration,
)
from processing.d497 import SpeedTerm, speed_term
from processing.errors import TlogError
from processing.forces import TractorGeometry, WeightTransfer
from processing.kinematics import LinkageFit

WorkMode = Literal["work-rate", "fuel", "depth"]
#: the implement's type: picks its ASABE D497 speed term (processing.d497)
ImplementType = Literal["narrow", "winged"]
WORK_MODES: tuple[str, ...] = ("work-rate", "fuel", "depth")
#: the controller's laws: ``tracking`` (integral trim of the estimated depth), ``study`` (the published law)
ControlLawName = Literal["tracking", "study"]
#: where the linkage, draught and speeds come from: the study's retrofit (pins, links, pots, axle heights, depth
#: wheel, encoders) or the tractor's own ISO 11783-7 messages alone (65093, 65096, 65097; ``processing.isobus_inputs``)
TractorProfile = Literal["retrofit", "isobus"]
CONTROL_LAWS: tuple[str, ...] = ("tracking", "study")

CHAINS: tuple[str, ...] = ("pins", "links", "pots", "encoders", "fuel", "gnss")
#: tlog's channels and the chain each belongs to.
CHANNELS: dict[str, str] = {
    "LLP": "pins",
    "RLP": "pins",
    "FTL": "links",
    "LLR": "links",
    "RLR": "links",
    "ELP": "pots",
    "FAH": "pots",
    "RAH": "pots",
    "AID": "pots",
    "FOS": "encoders",
    "FNS": "encoders",
    "ROS": "encoders",
    "RNS": "encoders",
    "SOG": "encoders",
    "FUEL": "fuel",
}
#: Channels a configuration may leave out (IID stands in for a missing depth wheel).
OPTIONAL_CHANNELS = frozenset({"AID"})


class ConfigError(TlogError, ValueError):
    """A configuration that cannot be used; ``errors`` holds one line per problem."""

    def __init__(self, source: str, errors: list[str]) -> None:
        self.source = source
        self.errors = list(errors)
        lines = "\n".join(f"  {e}" for e in self.errors)
        super().__init__(f"invalid configuration {source}:\n{lines}")


def _spec(lo: float | None = None, hi: float | None = None, unit: str = "", doc: str = "") -> dict[str, Any]:
    return {"min": lo, "max": hi, "unit": unit, "doc": doc}


def num(lo: float | None = None, hi: float | None = None, unit: str = "", default: Any = dataclasses.MISSING) -> Any:
    """A dataclass field with a physical range checked on load."""
    if default is dataclasses.MISSING:
        return field(metadata=_spec(lo, hi, unit))
    return field(default=default, metadata=_spec(lo, hi, unit))


@dataclass(frozen=True)
class TractorConfig:
    """The tractor: linkage geometry, axle heights, tyres, engine."""

    name: str
    h1_mm: float = num(100, 3000, "mm")
    h2_mm: float = num(100, 3000, "mm")
    h3_mm: float = num(100, 3000, "mm")
    l1_mm: float = num(-2000, 3000, "mm")
    l2_mm: float = num(-2000, 3000, "mm")
    l3_mm: float = num(-2000, 3000, "mm")
    wheelbase_mm: float = num(1000, 6000, "mm")
    fah_static_mm: float = num(100, 2000, "mm")
    rah_static_mm: float = num(100, 2000, "mm")
    front_tyre_stiffness_n_mm: float = num(50, 5000, "N/mm")
    rear_tyre_stiffness_n_mm: float = num(50, 5000, "N/mm")
    tyres_per_axle: int = num(2, 4, "")
    front_static_radius_mm: float = num(300, 1200, "mm")
    rear_static_radius_mm: float = num(300, 1200, "mm")
    front_static_load_kn: float = num(5, 300, "kN")
    rear_static_load_kn: float = num(5, 300, "kN")
    engine_speed_rpm: float = num(500, 3000, "rpm")
    engine_torque_nm: float = num(100, 10000, "N m")
    engine_power_kw: float = num(10, 1000, "kW")
    wheel_power_share: float = num(0.3, 1.0, "")
    front_drive_share: float = num(0.0, 1.0, "")
    lift_rod_lean_deg: float = num(0, 20, "deg")
    #: the GNSS antenna's height above the ground (for the relative elevation)
    antenna_height_m: float = num(0.5, 6.0, "m", default=3.1)
    #: weight transfer by the moments of every link force about the rear contact, or the study's Eq 3.12
    weight_transfer: WeightTransfer = "free-body"
    #: a loaded tyre's rolling radius changes by this fraction of its extra deflection (radial: about 1/3)
    rolling_radius_factor: float = num(0.0, 1.0, "", default=1.0 / 3.0)
    #: calibrate the driven wheels' rolling radii at zero slip on the headlands and apply them (processing.rolling)
    rolling_radius_calibration: bool = True
    #: the relative standard error of the static radii above, which weighs them against the headlands'
    #: estimate (processing.rolling.blend): inf (the default) gives them none, so the first headland
    #: replaces them; a stored calibration's start sets it (``tlog record``)
    rolling_radius_rel_std: float = num(1e-6, 1.0, "", default=math.inf)
    #: rolling resistance of the tractor and its vertical load, per kN of weight (advice)
    motion_resistance: float = num(0.0, 0.3, "", default=0.05)
    #: "isobus": the controller, display, summaries and maps run on the tractor's own messages alone
    profile: TractorProfile = "retrofit"
    #: the hitch map (65093 position % -> alpha deg, ascending coefficients; ``tlog can hitch-map``) and the
    #: positions it was fitted over; needed by the isobus profile
    hitch_map_coeffs: tuple[float, ...] = ()
    hitch_map_pct_min: float = num(0.0, 100.0, "%", default=0.0)
    hitch_map_pct_max: float = num(0.0, 100.0, "%", default=100.0)

    @property
    def geometry(self) -> TractorGeometry:
        return TractorGeometry(
            self.h1_mm, self.h2_mm, self.h3_mm, self.l1_mm, self.l2_mm, self.l3_mm, self.wheelbase_mm
        )

    @property
    def wheel_power_kw(self) -> float:
        """Power that reaches the wheels (kW)."""
        return self.engine_power_kw * self.wheel_power_share

    @property
    def weight_kn(self) -> float:
        """The tractor's static weight on its axles (kN)."""
        return self.front_static_load_kn + self.rear_static_load_kn


@dataclass(frozen=True)
class LinkageConfig:
    """Polynomial fits in alpha (deg), ascending coefficients."""

    beta_deg: tuple[float, ...]
    gamma_deg: tuple[float, ...]
    theta_deg: tuple[float, ...]
    iid_mm: tuple[float, ...]
    alpha_min_deg: float = num(-45, 45, "deg")
    alpha_max_deg: float = num(-45, 45, "deg")

    @property
    def fit(self) -> LinkageFit:
        return LinkageFit(
            self.beta_deg, self.gamma_deg, self.theta_deg, self.iid_mm, self.alpha_min_deg, self.alpha_max_deg
        )


@dataclass(frozen=True)
class ImplementConfig:
    """The implement: working width, tines and where its points sit."""

    name: str
    width_m: float = num(0.5, 20, "m")
    tines: int = num(1, 50, "")
    max_tines: int = num(1, 50, "")
    tip_to_ball_mm: float = num(100, 2000, "mm")
    tine_a_mm: float = num(-10000, 10000, "mm")
    tine_b_mm: float = num(-10000, 10000, "mm")
    ball_a_mm: float = num(-10000, 10000, "mm")
    ball_b_mm: float = num(-10000, 10000, "mm")
    depth_wheel_lever_mm: float = num(-3000, 3000, "mm")
    mast_height_mm: float = num(200, 1500, "mm")
    #: the antenna-to-tine lever arm: the tine this far behind and to the right of the GNSS antenna
    tine_behind_antenna_m: float = num(-20, 20, "m", default=2.77)
    tine_right_of_antenna_m: float = num(-10, 10, "m", default=0.0)
    #: the tine counts the frame takes (more tines change the spacing, not the width); empty: 1 to max_tines
    tine_options: tuple[float, ...] = ()
    #: the implement's maximum working speed (advice never goes beyond it)
    max_speed_km_h: float = num(1.0, 40.0, "km/h", default=8.0)
    #: the tine's compliance: the tip rides this much shallower per kN of draught than the predicted IID (the maps
    #: use it where the field has no depth wheel to fit it on)
    tine_compliance_mm_kn: float = num(-5.0, 20.0, "mm/kN", default=0.85)
    #: the depth estimator's start (the tracking law): the tip rides this much shallower per kN on the lower-link
    #: pins than the predicted IID (the study's IID excess over its depth wheel: 27 mm at about 63 kN on the pins),
    #: and its standard deviation; a recording starts from the one learnt beside a trusted depth wheel where the
    #: summary database holds one for this tractor and implement
    pin_compliance_mm_kn: float = num(0.0, 20.0, "mm/kN", default=0.43)
    pin_compliance_sd_mm_kn: float = num(0.0, 20.0, "mm/kN", default=0.2)
    #: the tine follows the tractor's climb this late (s): climbing, it works lag x the climb rate deeper than IID
    #: says; learnt beside a trusted depth wheel from this start (assumed: none known) and standard deviation
    #: (0: no climb term, as recordings made before it)
    tine_lag_s: float = num(0.0, 10.0, "s", default=0.0)
    tine_lag_sd_s: float = num(0.0, 10.0, "s", default=1.0)
    #: the implement's type ("narrow" or "winged" point): its ASABE D497 speed term, the one tlog uses everywhere
    type: ImplementType = "narrow"

    @property
    def speed_term(self) -> SpeedTerm:
        """ASABE D497's speed term of this implement's type."""
        return speed_term(self.type)

    @property
    def draught_speed_a(self) -> float:
        """D497's A of the implement's type."""
        return self.speed_term.a

    @property
    def draught_speed_c(self) -> float:
        """D497's C of the implement's type (per (km/h)^2)."""
        return self.speed_term.c

    @property
    def tine_counts(self) -> tuple[int, ...]:
        """The tine counts the frame takes."""
        return tuple(int(t) for t in self.tine_options) or tuple(range(1, self.max_tines + 1))


@dataclass(frozen=True)
class ChainConfig:
    """One sensor chain's acquisition: sample rate, block size, converter."""

    rate_hz: float = num(1, 10000, "Hz")
    block_samples: int = num(1, 1000, "")
    adc_bits: int = num(8, 24, "", default=16)
    adc_min_v: float = num(-20, 20, "V", default=-10.0)
    adc_max_v: float = num(-20, 20, "V", default=10.0)
    window_ms: float = num(1, 10000, "ms", default=200.0)

    @property
    def lsb_v(self) -> float:
        """Volts per ADC code."""
        return (self.adc_max_v - self.adc_min_v) / float(2**self.adc_bits - 1)

    @property
    def period_ns(self) -> int:
        return round(1e9 / self.rate_hz)


@dataclass(frozen=True)
class SensorConfig:
    """One physical input: which chain carries it, its calibration, its limits."""

    chain: str
    calibration: Calibration
    valid_min: float
    valid_max: float
    max_rate_per_s: float = num(0, 1e9, "unit/s", default=math.inf)
    stuck_samples: int = num(0, 1_000_000, "samples", default=0)


@dataclass(frozen=True)
class ValveConfig:
    """Linkage valve: alpha (deg) -> command voltage for lowering and raising."""

    lower_v: tuple[float, ...]
    raise_v: tuple[float, ...]
    v_min: float = num(-24, 24, "V")
    v_max: float = num(-24, 24, "V")
    #: the valve side hands the linkage back to the tractor's hitch control after this long without a command
    watchdog_ms: float = num(10, 10_000, "ms", default=200.0)


@dataclass(frozen=True)
class IsobusConfig:
    """The tractor's implement bus (ISO 11783), where tlog commands the rear hitch over it ([isobus])."""

    #: ``tlog record`` on hardware starts and supervises ``tlog node hitch`` (65090) as the valve side
    hitch_command: bool = False
    #: python-can interface and channel of the implement bus
    interface: str = "socketcan"
    channel: str = "can0"
    #: the fitted position-to-alpha map (``tlog can hitch-map``'s JSON); relative to the configuration's folder
    hitch_map: str | None = None
    #: the preferred source address (128-247 when self-configurable) and the NAME's identity number
    address: int = num(0, 253, "", default=0x80)
    identity: int = num(0, 2**21 - 1, "", default=0x2701)
    #: the 65090 sender thread's SCHED_FIFO priority (1-99); 0 leaves it in the ordinary scheduler
    realtime_priority: int = num(0, 99, "", default=0)


@dataclass(frozen=True)
class ControlConfig:
    """tlog's controller at start (changeable live)."""

    work_mode: WorkMode
    set_depth_mm: float = num(0, 800, "mm")
    enabled: bool = True
    rate_hz: float = num(10, 10000, "Hz", default=1000.0)
    smoothing_window_ms: float = num(1, 5000, "ms", default=100.0)
    smoothing_step_ms: float = num(1, 1000, "ms", default=10.0)
    correction_fraction: float = num(0.05, 1.0, "", default=0.7)
    settle_s: float = num(0.0, 10.0, "s", default=0.6)
    #: the implement's speed when the linkage lifts (Appendix E's step) and when it lowers (assumed: the study
    #: measures no lowering rate in work; of the order of lifting), for the law's wait
    lift_speed_mm_s: float = num(0.1, 1000.0, "mm/s", default=31.0)
    lower_speed_mm_s: float = num(0.1, 1000.0, "mm/s", default=30.0)
    feedforward: bool = True
    feedforward_window_ms: float = num(1, 10000, "ms", default=1000.0)
    derived_rate_hz: float = num(1, 1000, "Hz", default=50.0)
    #: ``tracking`` (the default) or ``study`` (the published law with its waits, to reproduce the study)
    law: ControlLawName = "tracking"
    #: the tracking law's integral time: the trim corrects the estimated depth's error over this long
    trim_tau_s: float = num(0.5, 120.0, "s", default=4.0)
    #: tracking: the pitch and sinkage feed-forward on top of the trim (``feedforward`` is the study law's)
    trim_feedforward: bool = False
    #: the depth's spread around its mean the fuel and work-rate modes plan their working depth for
    depth_spread_mm: float = num(0.0, 200.0, "mm", default=15.0)
    #: tracking: the weight of the preview from the front axle's path (0 switches it off)
    preview_gain: float = num(0.0, 1.0, "", default=0.0)


@dataclass(frozen=True)
class Config:
    """A complete, validated configuration."""

    tractor: TractorConfig
    linkage: LinkageConfig
    implement: ImplementConfig
    chains: dict[str, ChainConfig]
    sensors: dict[str, SensorConfig]
    valve: ValveConfig
    control: ControlConfig
    #: options of hardware sources by source name ([inputs.board], [inputs.can], ...)
    inputs: dict[str, dict[str, Any]] = field(default_factory=dict)
    isobus: IsobusConfig = field(default_factory=IsobusConfig)
    source: str = field(default="<string>", compare=False)
    text: str = field(default="", compare=False, repr=False)

    @property
    def fit(self) -> LinkageFit:
        return self.linkage.fit

    def cal(self, channel: str) -> Calibration:
        """The calibration of a channel."""
        return self.sensors[channel].calibration

    def has(self, channel: str) -> bool:
        return channel in self.sensors

    def identity(self) -> str:
        """A short digest of the calibrations and geometry: equal digests, equal physics."""
        return config_digest(self)


def config_digest(config: Config) -> str:
    """sha256 (first 16 hex digits) over everything but the text and source."""
    plain = as_plain(config)
    plain.pop("inputs", None)  # where the signals come from is not physics
    plain.pop("isobus", None)  # nor which bus carries the command
    blob = json.dumps(plain, sort_keys=True).encode()
    return hashlib.sha256(blob).hexdigest()[:16]


def as_plain(obj: Any) -> Any:
    """A configuration (or part of one) as plain dicts, lists and numbers, for
    JSON; a calibration carries its ``kind``, infinite limits become None."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        out = {
            f.name: as_plain(getattr(obj, f.name)) for f in dataclasses.fields(obj) if f.name not in ("source", "text")
        }
        kind = getattr(obj, "kind", None)
        if kind is not None:
            out["kind"] = kind
        return out
    if isinstance(obj, dict):
        return {k: as_plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [as_plain(v) for v in obj]
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj
