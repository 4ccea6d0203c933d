"""Scalar-or-array helpers: every model takes a float or a numpy array alike.

Arithmetic operators already work on both; only the transcendental functions
need a dispatch, so that a scalar call stays on ``math`` (sub-microsecond)
while an array call stays vectorised.
"""

from __future__ import annotations

import math
from typing import Any, TypeVar, overload

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]
Num = float | FloatArray
N = TypeVar("N", float, FloatArray)

_SCALARS = (float, int, np.floating, np.integer)


def is_scalar(x: object) -> bool:
    """True for a Python or numpy scalar number."""
    return isinstance(x, _SCALARS)


@overload
def as_num(x: float) -> float: ...
@overload
def as_num(x: FloatArray) -> FloatArray: ...
def as_num(x: Num) -> Num:
    """A float stays a float; anything else becomes a float64 array."""
    if isinstance(x, _SCALARS):
        return float(x)
    return np.asarray(x, dtype=np.float64)


def sin_deg(x: N) -> N:
    """sin of an angle in degrees."""
    if isinstance(x, _SCALARS):
        return math.sin(math.radians(x))
    return np.sin(np.radians(x))


def cos_deg(x: N) -> N:
    """cos of an angle in degrees."""
    if isinstance(x, _SCALARS):
        return math.cos(math.radians(x))
    return np.cos(np.radians(x))


def tan_deg(x: N) -> N:
    """tan of an angle in degrees."""
    if isinstance(x, _SCALARS):
        return math.tan(math.radians(x))
    return np.tan(np.radians(x))


def asin_deg(x: N) -> N:
    """asin in degrees; NaN outside [-1, 1] rather than an exception."""
    if isinstance(x, _SCALARS):
        v = float(x)
        return math.degrees(math.asin(v)) if -1.0 <= v <= 1.0 else math.nan
    with np.errstate(invalid="ignore"):
        return np.degrees(np.arcsin(x))


def sqrt(x: N) -> N:
    """Square root; NaN for negative input."""
    if isinstance(x, _SCALARS):
        v = float(x)
        return math.sqrt(v) if v >= 0.0 else math.nan
    with np.errstate(invalid="ignore"):
        return np.sqrt(x)


def clip(x: N, lo: float, hi: float) -> N:
    """Clamp to [lo, hi]."""
    if isinstance(x, _SCALARS):
        return min(max(float(x), lo), hi)
    return np.clip(x, lo, hi)


def where(cond: Any, a: Any, b: Any) -> Any:
    """Elementwise select that returns a float for scalar inputs."""
    if isinstance(cond, (bool, np.bool_)) and is_scalar(a) and is_scalar(b):
        return float(a) if cond else float(b)
    return np.where(cond, a, b).astype(np.float64)


def polyval(coeffs: tuple[float, ...], x: N) -> N:
    """Evaluate a polynomial with ascending coefficients by Horner's rule."""
    if isinstance(x, _SCALARS):
        xf = float(x)
        acc = coeffs[-1]
        for c in reversed(coeffs[:-1]):
            acc = acc * xf + c
        return acc
    xa = np.asarray(x, dtype=np.float64)
    if len(coeffs) == 1:
        return np.full_like(xa, coeffs[0])
    out = xa * coeffs[-1]
    out += coeffs[-2]
    for c in reversed(coeffs[:-2]):
        out *= xa
        out += c
    return out
