"""Configuration of one tractor, implement, sensor set and valve.

A configuration is TOML text. :func:`parse_config` validates all of it at once
and either returns a complete, frozen :class:`Config` or raises
:class:`ConfigError` listing every problem with the key that has it; loading
never half-succeeds. This module reads no files except the presets shipped
inside the package (:func:`load_preset`); files on disk are the caller's.
"""

from __future__ import annotations

import dataclasses
import difflib
import hashlib
import json
import math
import tomllib
import types
import typing
from dataclasses import dataclass, field
from importlib import resources
from typing import Any, Literal, get_args, get_origin, get_type_hints

from processing.calibration import (
    BridgeCal,
    Calibration,
    EncoderCal,
    FuelMeterCal,
    KmbPinCal,
    LinearCal,
    PolyCal,
    is_monotonic,
)
from processing.forces import TractorGeometry
from processing.kinematics import LinkageFit

WorkMode = Literal["work-rate", "fuel", "depth"]
WORK_MODES: tuple[str, ...] = ("work-rate", "fuel", "depth")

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


class ConfigError(ValueError):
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

    @property
    def geometry(self) -> TractorGeometry:
        return TractorGeometry(
            self.h1_mm, self.h2_mm, self.h3_mm, self.l1_mm, self.l2_mm, self.l3_mm, self.wheelbase_mm
        )

    @property
    def wheel_power_kw(self) -> float:
        """Power that reaches the wheels (kW)."""
        return self.engine_power_kw * self.wheel_power_share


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
    linkage_speed_mm_s: float = num(1.0, 1000.0, "mm/s", default=31.0)
    feedforward: bool = True
    feedforward_window_ms: float = num(1, 10000, "ms", default=1000.0)
    derived_rate_hz: float = num(1, 1000, "Hz", default=50.0)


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


_TOP_LEVEL = ("tractor", "linkage", "implement", "chains", "sensors", "valve", "control")
_OPTIONAL = ("inputs",)

_CAL_KINDS: dict[str, type] = {
    "linear": LinearCal,
    "poly": PolyCal,
    "kmb": KmbPinCal,
    "bridge": BridgeCal,
    "encoder": EncoderCal,
    "fuel_meter": FuelMeterCal,
}


def parse_config(text: str, source: str = "<string>") -> Config:
    """Validate TOML text into a :class:`Config`, or raise :class:`ConfigError`."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(source, [f"not valid TOML: {exc}"]) from None
    return build_config(data, source=source, text=text)


def build_config(data: dict[str, Any], source: str = "<dict>", text: str = "") -> Config:
    """Validate a parsed table into a :class:`Config`, or raise :class:`ConfigError`."""
    errors: list[str] = []
    _unknown_keys(data, _TOP_LEVEL + _OPTIONAL, "", errors)
    for key in _TOP_LEVEL:
        if key not in data:
            errors.append(f"{key}: missing section [{key}]")
    parts: dict[str, Any] = {}
    simple: dict[str, type] = {
        "tractor": TractorConfig,
        "linkage": LinkageConfig,
        "implement": ImplementConfig,
        "valve": ValveConfig,
        "control": ControlConfig,
    }
    for key, cls in simple.items():
        if key in data:
            parts[key] = _build(cls, data[key], key, errors)
    if "chains" in data:
        parts["chains"] = _build_chains(data["chains"], errors)
    if "sensors" in data:
        parts["sensors"] = _build_sensors(data["sensors"], errors)
    if "inputs" in data:
        parts["inputs"] = _build_inputs(data["inputs"], errors)
    if not errors:
        _cross_checks(parts, errors)
    if errors:
        raise ConfigError(source, errors)
    return Config(source=source, text=text, **parts)


def load_preset(name: str) -> Config:
    """A preset shipped with tlog (``mf8480``: MF 8480 with the 3.3 m sub-soiler)."""
    return parse_config(preset_text(name), source=f"preset:{name}")


def preset_names() -> list[str]:
    """Names of the presets shipped with tlog."""
    root = resources.files("processing") / "presets"
    return sorted(p.name[:-5] for p in root.iterdir() if p.name.endswith(".toml"))


def preset_text(name: str) -> str:
    """The TOML text of a preset."""
    if name not in preset_names():
        raise ConfigError(f"preset:{name}", [f"no preset named {name!r} (presets: {', '.join(preset_names())})"])
    return (resources.files("processing") / "presets" / f"{name}.toml").read_text(encoding="utf-8")


def config_digest(config: Config) -> str:
    """sha256 (first 16 hex digits) over everything but the text and source."""
    plain = as_plain(config)
    plain.pop("inputs", None)  # where the signals come from is not physics
    blob = json.dumps(plain, sort_keys=True).encode()
    return hashlib.sha256(blob).hexdigest()[:16]


def config_from_plain(data: dict[str, Any], source: str = "<json>") -> Config:
    """The inverse of :func:`as_plain` (a recording's ``tlog-config.json``):
    None stood for an infinite limit, which is every such key's default."""

    def drop(v: Any) -> Any:
        if isinstance(v, dict):
            return {k: drop(x) for k, x in v.items() if x is not None}
        if isinstance(v, list):
            return [drop(x) for x in v]
        return v

    return build_config(drop(data), source=source)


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


# --- the validator ---------------------------------------------------------


def _unknown_keys(table: dict[str, Any], known: typing.Iterable[str], path: str, errors: list[str]) -> None:
    known = list(known)
    for key in table:
        if key not in known:
            near = difflib.get_close_matches(key, known, n=1)
            hint = f" (did you mean {near[0]!r}?)" if near else f" (known keys: {', '.join(known)})"
            errors.append(f"{_join(path, key)}: unknown key{hint}")


def _join(path: str, key: str) -> str:
    return f"{path}.{key}" if path else key


def _build(
    cls: type,
    table: Any,
    path: str,
    errors: list[str],
    skip: tuple[str, ...] = (),
    extra: dict[str, Any] | None = None,
) -> Any:
    if not isinstance(table, dict):
        errors.append(f"{path}: expected a table, got {_tname(table)}")
        return None
    fields = [f for f in dataclasses.fields(cls) if f.init and f.name not in skip]
    hints = get_type_hints(cls)
    _unknown_keys({k: v for k, v in table.items() if k not in skip}, [f.name for f in fields], path, errors)
    values: dict[str, Any] = dict(extra or {})
    ok = True
    for f in fields:
        key = _join(path, f.name)
        if f.name not in table:
            if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
                errors.append(f"{key}: missing")
                ok = False
            continue
        before = len(errors)
        values[f.name] = _coerce(hints[f.name], table[f.name], key, errors, f.metadata)
        ok = ok and len(errors) == before
    if not ok:
        return None
    try:
        return cls(**values)
    except (ValueError, TypeError) as exc:
        errors.append(f"{path}: {exc}")
        return None


def _coerce(tp: Any, value: Any, key: str, errors: list[str], meta: typing.Mapping[str, Any]) -> Any:
    origin = get_origin(tp)
    if origin is typing.Union or origin is types.UnionType:
        args = [a for a in get_args(tp) if a is not type(None)]
        if value is None:
            return None
        return _coerce(args[0], value, key, errors, meta)
    if origin is Literal:
        choices = get_args(tp)
        if value not in choices:
            errors.append(f"{key}: must be one of {', '.join(map(repr, choices))}, got {value!r}")
        return value
    if origin is tuple:
        if not isinstance(value, list) or not value:
            errors.append(f"{key}: expected a non-empty list of numbers, got {_tname(value)}")
            return None
        out = []
        for i, v in enumerate(value):
            out.append(_coerce(float, v, f"{key}[{i}]", errors, {}))
        return tuple(out)
    if tp is bool:
        if not isinstance(value, bool):
            errors.append(f"{key}: expected true or false, got {_tname(value)}")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            errors.append(f"{key}: expected a whole number, got {_tname(value)}")
            return value
        _range(float(value), key, errors, meta)
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            errors.append(f"{key}: expected a number, got {_tname(value)}")
            return value
        v = float(value)
        if math.isnan(v):
            errors.append(f"{key}: must be a number, got nan")
            return v
        _range(v, key, errors, meta)
        return v
    if tp is str:
        if not isinstance(value, str) or not value.strip():
            errors.append(f"{key}: expected a non-empty string, got {_tname(value)}")
        return value
    raise TypeError(f"no validator for {tp!r} at {key}")  # a programming error, not a user one


def _range(v: float, key: str, errors: list[str], meta: typing.Mapping[str, Any]) -> None:
    lo, hi, unit = meta.get("min"), meta.get("max"), meta.get("unit", "")
    if (lo is not None and v < lo) or (hi is not None and v > hi):
        u = f" {unit}" if unit else ""
        errors.append(f"{key}: {v:g}{u} is outside the physical range {lo:g} to {hi:g}{u}")


def _tname(value: Any) -> str:
    if isinstance(value, dict):
        return "a table"
    if isinstance(value, list):
        return "a list"
    if isinstance(value, bool):
        return f"boolean {str(value).lower()}"
    if isinstance(value, str):
        return f"string {value!r}"
    return f"{type(value).__name__} {value!r}"


def _build_inputs(table: Any, errors: list[str]) -> dict[str, dict[str, Any]]:
    """[inputs.<source>] tables: the options each hardware source is opened
    with (the source checks their names and values when it opens)."""
    out: dict[str, dict[str, Any]] = {}
    if not isinstance(table, dict):
        errors.append(f"inputs: expected a table of source tables, got {_tname(table)}")
        return out
    for name, opts in table.items():
        if not isinstance(opts, dict):
            errors.append(f"inputs.{name}: expected a table of options, got {_tname(opts)}")
            continue
        for k, v in opts.items():
            inner = v.values() if isinstance(v, dict) else [v]  # one level of table: [inputs.can.map]
            if not all(isinstance(x, str | int | float | bool | list) for x in inner):
                errors.append(f"inputs.{name}.{k}: expected a string, number, boolean, list or table of them, "
                              f"got {_tname(v)}")
        out[name] = dict(opts)
    return out


def _build_chains(table: Any, errors: list[str]) -> dict[str, ChainConfig]:
    out: dict[str, ChainConfig] = {}
    if not isinstance(table, dict):
        errors.append(f"chains: expected a table, got {_tname(table)}")
        return out
    _unknown_keys(table, CHAINS, "chains", errors)
    for name in CHAINS:
        if name not in table:
            errors.append(f"chains.{name}: missing")
            continue
        c = _build(ChainConfig, table[name], f"chains.{name}", errors)
        if c is not None:
            if not c.adc_min_v < c.adc_max_v:
                errors.append(f"chains.{name}: adc_min_v must be below adc_max_v")
            out[name] = c
    return out


_CAL_RANGES: dict[str, tuple[float, float, str]] = {
    "supply_v": (4.0, 36.0, "V"),
    "range_kn": (1.0, 2000.0, "kN"),
    "excitation_v": (0.5, 24.0, "V"),
    "gain": (0.01, 100000.0, ""),
    "pulses_per_rev": (1.0, 100000.0, ""),
    "radius_mm": (10.0, 3000.0, "mm"),
    "cm3_per_pulse": (0.001, 1000.0, "cm3"),
    "zero_fraction": (0.0, 1.0, ""),
    "span_fraction": (0.01, 1.0, ""),
}


def _build_calibration(table: Any, path: str, errors: list[str]) -> Calibration | None:
    if not isinstance(table, dict):
        errors.append(f"{path}: expected a table, got {_tname(table)}")
        return None
    kind = table.get("kind")
    if kind not in _CAL_KINDS:
        errors.append(f"{path}.kind: must be one of {', '.join(map(repr, _CAL_KINDS))}, got {kind!r}")
        return None
    cls = _CAL_KINDS[kind]
    before = len(errors)
    params = {k: v for k, v in table.items() if k != "kind"}
    # per-parameter physical ranges for the calibration classes' own fields
    for k, (lo, hi, unit) in _CAL_RANGES.items():
        if k in params and isinstance(params[k], (int, float)) and not isinstance(params[k], bool):
            _range(float(params[k]), f"{path}.{k}", errors, {"min": lo, "max": hi, "unit": unit})
    for k in ("sensitivity", "sensitivity_mv_kn"):
        if k in params and isinstance(params[k], (int, float)) and params[k] == 0:
            errors.append(f"{path}.{k}: must not be zero")
    if "sign" in params and params["sign"] not in (-1, 1, -1.0, 1.0):
        errors.append(f"{path}.sign: must be 1 or -1, got {params['sign']!r}")
    cal = _build(cls, params, path, errors)
    if len(errors) > before:
        return None
    return typing.cast("Calibration | None", cal)


def _build_sensors(table: Any, errors: list[str]) -> dict[str, SensorConfig]:
    out: dict[str, SensorConfig] = {}
    if not isinstance(table, dict):
        errors.append(f"sensors: expected a table, got {_tname(table)}")
        return out
    _unknown_keys(table, CHANNELS, "sensors", errors)
    for name, chain in CHANNELS.items():
        path = f"sensors.{name}"
        if name not in table:
            if name not in OPTIONAL_CHANNELS:
                errors.append(f"{path}: missing")
            continue
        t = table[name]
        if not isinstance(t, dict):
            errors.append(f"{path}: expected a table, got {_tname(t)}")
            continue
        before = len(errors)
        cal = None
        if "calibration" in t:
            cal = _build_calibration(t["calibration"], f"{path}.calibration", errors)
        else:
            errors.append(f"{path}.calibration: missing")
        rest = {k: v for k, v in t.items() if k != "calibration"}
        sc = _build(SensorConfig, rest, path, errors, skip=("calibration",), extra={"calibration": cal})
        if len(errors) > before or sc is None or cal is None:
            continue
        if sc.chain != chain:
            errors.append(f"{path}.chain: {name} belongs to chain {chain!r}, got {sc.chain!r}")
        if not sc.valid_min < sc.valid_max:
            errors.append(f"{path}: valid_min must be below valid_max")
        out[name] = sc
    return out


def _cross_checks(parts: dict[str, Any], errors: list[str]) -> None:
    valve: ValveConfig = parts["valve"]
    linkage: LinkageConfig = parts["linkage"]
    imp: ImplementConfig = parts["implement"]
    if not valve.v_min < valve.v_max:
        errors.append("valve: v_min must be below v_max")
    if not linkage.alpha_min_deg < linkage.alpha_max_deg:
        errors.append("linkage: alpha_min_deg must be below alpha_max_deg")
    else:
        lo, hi = linkage.alpha_min_deg, linkage.alpha_max_deg
        for key, coeffs in (
            ("linkage.iid_mm", linkage.iid_mm),
            ("valve.lower_v", valve.lower_v),
            ("valve.raise_v", valve.raise_v),
        ):
            if not is_monotonic(coeffs, lo, hi):
                errors.append(f"{key}: not monotonic over alpha {lo:g} to {hi:g} deg")
    if imp.tines > imp.max_tines:
        errors.append(f"implement.tines: {imp.tines} is more than max_tines {imp.max_tines}")
    ctl: ControlConfig = parts["control"]
    if ctl.smoothing_step_ms > ctl.smoothing_window_ms:
        errors.append("control.smoothing_step_ms: must not exceed smoothing_window_ms")
