"""Loading a configuration: TOML text validated all at once.

:func:`parse_config` either returns a complete, frozen :class:`Config` or raises
:class:`ConfigError` listing every problem with the key that has it; loading
never half-succeeds. This module reads no files except the presets shipped
inside the package (:func:`load_preset`); files on disk are the caller's.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import tomllib
import types
import typing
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
from processing.config.model import (
    CHAINS,
    CHANNELS,
    OPTIONAL_CHANNELS,
    ChainConfig,
    Config,
    ConfigError,
    ControlConfig,
    ImplementConfig,
    IsobusConfig,
    LinkageConfig,
    SensorConfig,
    TractorConfig,
    ValveConfig,
)
from processing.d497 import IMPLEMENT_TYPES, SPEED_TERMS

_TOP_LEVEL = ("tractor", "linkage", "implement", "chains", "sensors", "valve", "control")
_OPTIONAL = ("inputs", "isobus")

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
        "isobus": IsobusConfig,
    }
    imp = data.get("implement")
    if isinstance(imp, dict):
        for k in _LEGACY_SPEED:
            if k in imp:
                errors.append(f"implement.{k}: no longer set by number; the implement's type picks ASABE D497's "
                              f"speed term: type = {' or '.join(map(repr, IMPLEMENT_TYPES))}")  # fmt: skip
        imp = {k: v for k, v in imp.items() if k not in _LEGACY_SPEED}
        data = {**data, "implement": imp}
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


def config_from_plain(data: dict[str, Any], source: str = "<json>") -> Config:
    """The inverse of :func:`as_plain` (a recording's ``tlog-config.json``):
    None stood for an infinite limit, which is every such key's default."""

    def drop(v: Any) -> Any:
        if isinstance(v, dict):
            return {k: drop(x) for k, x in v.items() if x is not None}
        if isinstance(v, list):
            return [drop(x) for x in v]
        return v

    data = _legacy_speed_term(drop(data))
    tr = data.get("tractor")
    if isinstance(tr, dict) and tr.get("hitch_map_coeffs") == []:
        # no hitch map (the retrofit's): as_plain writes the empty default, which a TOML file never holds
        tr = {k: v for k, v in tr.items() if k != "hitch_map_coeffs"}
        data = {**data, "tractor": tr}
    if isinstance(tr, dict) and "rolling_radius_calibration" not in tr:
        # made before the live calibration: its slip used the configured radius throughout
        data = {**data, "tractor": {**tr, "rolling_radius_calibration": False}}
    imp = data.get("implement")
    if isinstance(imp, dict) and "tine_lag_sd_s" not in imp:
        # made before the estimator's climb term: its estimator had none
        data = {**data, "implement": {**imp, "tine_lag_sd_s": 0.0}}
    return build_config(data, source=source)


_LEGACY_SPEED = ("draught_speed_a", "draught_speed_c")


def _legacy_speed_term(data: dict[str, Any]) -> dict[str, Any]:
    """A recording made before ``[implement] type``: its D497 A and C named
    the implement's type (226/1.8 narrow, 294/2.4 winged); other values are
    left for the validator to report."""
    imp = data.get("implement")
    if not isinstance(imp, dict) or "type" in imp or not all(k in imp for k in _LEGACY_SPEED):
        return data
    for kind, term in SPEED_TERMS.items():
        if (imp[_LEGACY_SPEED[0]], imp[_LEGACY_SPEED[1]]) == (term.a, term.c):
            rest = {k: v for k, v in imp.items() if k not in _LEGACY_SPEED}
            return {**data, "implement": {**rest, "type": kind}}
    return data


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
    if imp.tine_options:
        bad = [t for t in imp.tine_options if t != int(t) or not 1 <= t <= imp.max_tines]
        if bad:
            errors.append(
                f"implement.tine_options: {bad} are not whole tine counts from 1 to max_tines {imp.max_tines}"
            )
        elif imp.tines not in imp.tine_counts:
            errors.append(f"implement.tines: {imp.tines} is not one of tine_options {list(imp.tine_counts)}")
    iso: IsobusConfig | None = parts.get("isobus")
    if iso is not None and iso.hitch_command and not iso.hitch_map:
        errors.append("isobus.hitch_map: hitch_command needs the fitted map (`tlog can hitch-map`'s JSON)")
    tr: TractorConfig = parts["tractor"]
    if tr.profile == "isobus" and len(tr.hitch_map_coeffs) < 2:
        errors.append("tractor.hitch_map_coeffs: the isobus profile needs the hitch map (tlog can hitch-map)")
    ctl: ControlConfig = parts["control"]
    if ctl.smoothing_step_ms > ctl.smoothing_window_ms:
        errors.append("control.smoothing_step_ms: must not exceed smoothing_window_ms")
