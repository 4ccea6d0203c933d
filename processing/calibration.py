"""Raw -> engineering-unit conversions, each with its inverse.

Every calibration has ``to_eng(raw)`` and ``to_raw(eng)`` that take a float or
a numpy array. The inverse is what the simulator uses to make raw signals, and
what a test uses to check a conversion both ways.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from processing._num import FloatArray, N, Num, clip, is_scalar, polyval, sqrt, where


class Calibration(Protocol):
    """A raw -> engineering conversion with its inverse."""

    kind: str
    unit: str
    raw_unit: str

    def to_eng(self, raw: N) -> N: ...

    def to_raw(self, eng: N) -> N: ...

    def raw_window(self) -> tuple[float, float]:
        """The raw values beyond which the signal is not a measurement (an
        open or shorted sensor, an amplifier in saturation)."""
        ...


@dataclass(frozen=True)
class LinearCal:
    """eng = (raw - zero_raw) / sensitivity; sensitivity in raw units per eng unit."""

    zero_raw: float
    sensitivity: float
    unit: str = ""
    raw_unit: str = "V"
    raw_min: float = -math.inf
    raw_max: float = math.inf
    kind: str = field(default="linear", init=False)

    def to_eng(self, raw: N) -> N:
        return (raw - self.zero_raw) / self.sensitivity

    def to_raw(self, eng: N) -> N:
        return eng * self.sensitivity + self.zero_raw

    def raw_window(self) -> tuple[float, float]:
        return (self.raw_min, self.raw_max)

    @staticmethod
    def rows_to_eng(cals: list[LinearCal], raw: FloatArray) -> FloatArray:
        """``to_eng`` of each row of ``raw`` by its calibration, in one pass (the same operations)."""
        zero = np.array([[c.zero_raw] for c in cals])
        sens = np.array([[c.sensitivity] for c in cals])
        return (raw - zero) / sens  # type: ignore[no-any-return]


@dataclass(frozen=True)
class PolyCal:
    """eng = c0 + c1*raw + c2*raw^2 + ... on [raw_min, raw_max], where it is monotonic."""

    coeffs: tuple[float, ...]
    raw_min: float
    raw_max: float
    unit: str = ""
    raw_unit: str = "V"
    kind: str = field(default="poly", init=False)

    def __post_init__(self) -> None:
        if not self.coeffs:
            raise ValueError("a polynomial needs at least one coefficient")
        if not self.raw_min < self.raw_max:
            raise ValueError("raw_min must be below raw_max")
        if not is_monotonic(self.coeffs, self.raw_min, self.raw_max):
            raise ValueError(f"polynomial {self.coeffs} is not monotonic on [{self.raw_min}, {self.raw_max}]")

    def to_eng(self, raw: N) -> N:
        return polyval(self.coeffs, raw)

    def to_raw(self, eng: N) -> N:
        return poly_inverse(self.coeffs, eng, self.raw_min, self.raw_max)

    def raw_window(self) -> tuple[float, float]:
        return (self.raw_min, self.raw_max)


@dataclass(frozen=True)
class KmbPinCal:
    """Bosch KMB ratiometric draught pin.

    The signal is ``zero_fraction`` of the supply at no load and moves by
    ``span_fraction`` of the supply over the full ``range_kn``; ``sign`` sets
    which way a draught pull reads. The electrically measurable overload is
    +1.2 F (pressure) to -1.5 F (tension); a signal outside that window is an
    open or shorted sensor, not a force.
    """

    supply_v: float = 10.0
    range_kn: float = 90.0
    sign: float = -1.0
    zero_fraction: float = 0.5
    span_fraction: float = 0.25
    overload_pressure: float = 1.2
    overload_tension: float = 1.5
    unit: str = "kN"
    raw_unit: str = "V"
    kind: str = field(default="kmb", init=False)

    def sensitivity_v_kn(self, supply_v: float | None = None) -> float:
        """Volts per kN at a supply voltage."""
        s = self.supply_v if supply_v is None else supply_v
        return self.span_fraction * s / self.range_kn

    def to_eng(self, raw: N, supply_v: Num | None = None) -> N:
        s: Num = self.supply_v if supply_v is None else supply_v
        return self.sign * (raw - self.zero_fraction * s) / (self.span_fraction * s) * self.range_kn  # type: ignore[return-value]

    def to_raw(self, eng: N, supply_v: Num | None = None) -> N:
        s: Num = self.supply_v if supply_v is None else supply_v
        return self.zero_fraction * s + eng / self.range_kn * self.span_fraction * s / self.sign  # type: ignore[return-value]

    def raw_window(self, supply_v: float | None = None) -> tuple[float, float]:
        s = self.supply_v if supply_v is None else supply_v
        return (
            s * (self.zero_fraction - self.overload_tension * self.span_fraction),
            s * (self.zero_fraction + self.overload_pressure * self.span_fraction),
        )

    @staticmethod
    def rows_to_eng(cals: list[KmbPinCal], raw: FloatArray, supply_v: float | None = None) -> FloatArray:
        """``to_eng`` of each row of ``raw`` by its calibration, in one pass (the same operations)."""
        ss = [c.supply_v if supply_v is None else supply_v for c in cals]
        sign = np.array([[c.sign] for c in cals])
        zero = np.array([[c.zero_fraction * s] for c, s in zip(cals, ss, strict=True)])
        span = np.array([[c.span_fraction * s] for c, s in zip(cals, ss, strict=True)])
        rng = np.array([[c.range_kn] for c in cals])
        return sign * (raw - zero) / span * rng  # type: ignore[no-any-return]


@dataclass(frozen=True)
class BridgeCal:
    """Strain-gauged full bridge behind an amplifier.

    ``sensitivity_mv_kn`` is the amplified output per kN at ``excitation_v``
    and ``gain`` (as calibrated); the bridge is ratiometric, so a measured
    excitation rescales it.
    """

    excitation_v: float
    gain: float
    sensitivity_mv_kn: float
    zero_v: float = 0.0
    amp_min_v: float = -10.0
    amp_max_v: float = 10.0
    unit: str = "kN"
    raw_unit: str = "V"
    kind: str = field(default="bridge", init=False)

    def bridge_mv_v_kn(self) -> float:
        """Bridge sensitivity before the amplifier, mV per V of excitation per kN."""
        return self.sensitivity_mv_kn / self.gain / self.excitation_v

    def _v_per_kn(self, excitation_v: Num | None) -> Num:
        k = self.sensitivity_mv_kn / 1000.0
        if excitation_v is None:
            return k
        return k * excitation_v / self.excitation_v

    def to_eng(self, raw: N, excitation_v: Num | None = None) -> N:
        return (raw - self.zero_v) / self._v_per_kn(excitation_v)  # type: ignore[return-value]

    def to_raw(self, eng: N, excitation_v: Num | None = None) -> N:
        return eng * self._v_per_kn(excitation_v) + self.zero_v  # type: ignore[return-value]

    def raw_window(self) -> tuple[float, float]:
        # an amplifier at its rail is saturated, not measuring
        return (self.amp_min_v + 0.05, self.amp_max_v - 0.05)

    @staticmethod
    def rows_to_eng(cals: list[BridgeCal], raw: FloatArray, excitation_v: float | None = None) -> FloatArray:
        """``to_eng`` of each row of ``raw`` by its calibration, in one pass (the same operations)."""
        zero = np.array([[c.zero_v] for c in cals])
        per = np.array([[c._v_per_kn(excitation_v)] for c in cals])
        return (raw - zero) / per  # type: ignore[no-any-return]


@dataclass(frozen=True)
class EncoderCal:
    """Pulse counts per sample interval -> angular speed (rad/s) or, with a
    radius, surface speed (m/s)."""

    pulses_per_rev: float = 128.0
    radius_mm: float | None = None
    unit: str = "rad/s"
    raw_unit: str = "pulses"
    kind: str = field(default="encoder", init=False)

    def _per_pulse(self) -> float:
        rad = 2.0 * math.pi / self.pulses_per_rev
        return rad if self.radius_mm is None else rad * self.radius_mm / 1000.0

    def to_eng(self, raw: N, dt_s: float = 1.0) -> N:
        return raw * (self._per_pulse() / dt_s)

    def to_raw(self, eng: N, dt_s: float = 1.0) -> N:
        return eng * (dt_s / self._per_pulse())

    def raw_window(self) -> tuple[float, float]:
        return (0.0, math.inf)


@dataclass(frozen=True)
class FuelMeterCal:
    """Flow-meter pulses per sample interval -> fuel rate (L/h)."""

    cm3_per_pulse: float = 1.0
    unit: str = "L/h"
    raw_unit: str = "pulses"
    kind: str = field(default="fuel_meter", init=False)

    def to_eng(self, raw: N, dt_s: float = 1.0) -> N:
        # pulses/s * cm3 * 3600 s/h / 1000 cm3/L
        return raw / dt_s * self.cm3_per_pulse * 3.6

    def to_raw(self, eng: N, dt_s: float = 1.0) -> N:
        return eng * dt_s / (self.cm3_per_pulse * 3.6)

    def raw_window(self) -> tuple[float, float]:
        return (0.0, math.inf)


def pin_force_worksheet_kn(u_v: N) -> N:
    """The bench worksheet's pin conversion, F = (4.95 V - U) / 0.0275 V/kN."""
    return (4.95 - u_v) / 0.0275


def poly_derivative(coeffs: tuple[float, ...]) -> tuple[float, ...]:
    """Ascending coefficients of the derivative."""
    if len(coeffs) <= 1:
        return (0.0,)
    return tuple(i * c for i, c in enumerate(coeffs) if i > 0)


def is_monotonic(coeffs: tuple[float, ...], lo: float, hi: float) -> bool:
    """True when the polynomial is strictly monotonic on [lo, hi]."""
    d = poly_derivative(coeffs)
    if all(c == 0.0 for c in d):
        return False
    # the derivative may touch zero only at an end of the domain
    xs = np.linspace(lo, hi, 513)
    dv = polyval(d, xs)
    inner = dv[1:-1]
    return bool(np.all(inner > 0.0) or np.all(inner < 0.0))


def poly_inverse(coeffs: tuple[float, ...], y: N, lo: float, hi: float) -> N:
    """Inverse of a polynomial monotonic on [lo, hi]; NaN outside its image."""
    if len(coeffs) == 2:
        return (y - coeffs[0]) / coeffs[1]
    if len(coeffs) == 3 and coeffs[2] != 0.0:
        return _quadratic_inverse(coeffs, y, lo, hi)
    return _bisect_inverse(coeffs, y, lo, hi)


def _quadratic_inverse(coeffs: tuple[float, ...], y: N, lo: float, hi: float) -> N:
    c0, c1, c2 = coeffs
    disc = sqrt(c1 * c1 - 4.0 * c2 * (c0 - y))
    r1 = (-c1 + disc) / (2.0 * c2)
    r2 = (-c1 - disc) / (2.0 * c2)
    mid = 0.5 * (lo + hi)
    # the branch that contains the domain is the root on the same side of the vertex
    vertex = -c1 / (2.0 * c2)
    use_r1 = (r1 - vertex) * (mid - vertex) >= 0.0
    if is_scalar(y):
        return float(r1 if use_r1 else r2)  # type: ignore[return-value]
    return where(use_r1, r1, r2)  # type: ignore[no-any-return]


def _bisect_inverse(coeffs: tuple[float, ...], y: N, lo: float, hi: float) -> N:
    scalar = is_scalar(y)
    ya: FloatArray = np.atleast_1d(np.asarray(y, dtype=np.float64))
    increasing = polyval(coeffs, hi) > polyval(coeffs, lo)
    a = np.full_like(ya, lo)
    b = np.full_like(ya, hi)
    for _ in range(64):
        m = 0.5 * (a + b)
        fm = polyval(coeffs, m)
        go_right = (fm < ya) if increasing else (fm > ya)
        a = np.where(go_right, m, a)
        b = np.where(go_right, b, m)
    x = 0.5 * (a + b)
    ylo, yhi = sorted((polyval(coeffs, lo), polyval(coeffs, hi)))
    x = np.where((ya < ylo - 1e-12) | (ya > yhi + 1e-12), np.nan, x)
    if scalar:
        return float(x[0])  # type: ignore[return-value]
    return x  # type: ignore[return-value]


def adc_counts(volts: N, lsb_v: float, offset_v: float = 0.0, bits: int = 16) -> N:
    """Volts -> nearest ADC code (clamped to the converter's range)."""
    full = float(2**bits - 1)
    codes = clip((volts - offset_v) / lsb_v, 0.0, full)
    if is_scalar(codes):
        return float(round(codes))  # type: ignore[call-overload, return-value]
    return np.rint(codes)  # type: ignore[no-any-return]
