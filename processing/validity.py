"""Validity checks on a channel's samples. Each check sets a bit; a flagged
sample is still published and recorded, but never used by the controller."""

from __future__ import annotations

import math
import operator
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from processing._num import FloatArray

OK = 0
OUT_OF_RANGE = 1 << 0  #: engineering value outside valid_min..valid_max
ELECTRICAL = 1 << 1  #: raw signal outside the electrical window: open or shorted sensor
STUCK = 1 << 2  #: raw value frozen for stuck_samples samples
RATE = 1 << 3  #: changed faster than max_rate_per_s
MISSING = 1 << 4  #: no sample where one was due (a gap before this one)
NOT_AVAILABLE = 1 << 5  #: the source said "not available" (J1939 0xFF..)
SOURCE_ERROR = 1 << 6  #: the source said "error" (J1939 0xFE..)
NOT_FINITE = 1 << 7  #: NaN or infinite

SMALL_BLOCK = 32  #: up to this many samples a block is checked over Python floats (fewer calls than numpy)

FLAG_NAMES: dict[int, str] = {
    OUT_OF_RANGE: "out_of_range",
    ELECTRICAL: "electrical",
    STUCK: "stuck",
    RATE: "rate",
    MISSING: "missing",
    NOT_AVAILABLE: "not_available",
    SOURCE_ERROR: "source_error",
    NOT_FINITE: "not_finite",
}


def flag_names(bits: int) -> list[str]:
    """Names of the bits set in a flag word."""
    return [name for bit, name in FLAG_NAMES.items() if bits & bit]


@dataclass
class ChannelCheck:
    """Stateful limit checks for one channel, carried across blocks."""

    valid_min: float
    valid_max: float
    raw_min: float = -math.inf
    raw_max: float = math.inf
    max_rate_per_s: float = math.inf
    stuck_samples: int = 0
    last_value: float = math.nan
    last_raw: float = math.nan
    same_count: int = 0
    #: whether the last block checked had a flagged sample
    flagged: bool = False

    def __post_init__(self) -> None:
        # short blocks are checked over floats, where only finite limits keep infinities out of the rate check
        self._finite_limits = math.isfinite(self.valid_min) and math.isfinite(self.valid_max)

    def check(
        self,
        raw: FloatArray,
        value: FloatArray,
        dt_s: float,
        floats: tuple[list[float], list[float]] | None = None,
    ) -> npt.NDArray[np.uint32]:
        """Flag words for a block of samples (raw and engineering values;
        ``floats``: the same as lists of floats, when the caller has them)."""
        raw = np.asarray(raw, dtype=np.float64)
        value = np.asarray(value, dtype=np.float64)
        if value.size and self._all_good(raw, value, dt_s, floats):
            self.flagged = False
            return np.zeros(value.shape, dtype=np.uint32)
        flags = np.zeros(value.shape, dtype=np.uint32)
        finite = np.isfinite(value)
        flags[~finite] |= NOT_FINITE
        with np.errstate(invalid="ignore"):
            flags[finite & ((value < self.valid_min) | (value > self.valid_max))] |= OUT_OF_RANGE
            flags[(raw < self.raw_min) | (raw > self.raw_max)] |= ELECTRICAL
        if math.isfinite(self.max_rate_per_s) and value.size:
            prev = np.concatenate(([self.last_value], value[:-1]))
            with np.errstate(invalid="ignore"):
                fast = np.abs(value - prev) > self.max_rate_per_s * dt_s
            flags[fast] |= RATE
        if self.stuck_samples > 0 and raw.size:
            flags |= self._stuck(raw)
        if value.size:
            self.last_value = float(value[-1])
        self.flagged = bool(flags.any())
        return flags

    def _all_good(
        self, raw: FloatArray, value: FloatArray, dt_s: float, floats: tuple[list[float], list[float]] | None = None
    ) -> bool:
        """The common case, in a few reductions: nothing to flag. Updates the carried state."""
        if value.size <= SMALL_BLOCK and self._finite_limits:
            raw_l, value_l = floats if floats is not None else (raw.tolist(), value.tolist())
            return self._all_good_small(raw_l, value_l, dt_s)
        vmin, vmax = float(value.min()), float(value.max())
        if not (self.valid_min <= vmin and vmax <= self.valid_max):  # also false for NaN
            return False
        if not (self.raw_min <= float(raw.min()) and float(raw.max()) <= self.raw_max):
            return False
        if math.isfinite(self.max_rate_per_s):
            lim = self.max_rate_per_s * dt_s
            if value.size > 1 and float(np.abs(np.diff(value)).max()) > lim:
                return False
            if self.last_value == self.last_value and abs(float(value[0]) - self.last_value) > lim:
                return False
        if self.stuck_samples > 0:
            # run[i] = samples in a row equal to the one before, as in _stuck
            carry = self.same_count + 1 if raw[0] == self.last_raw else 0
            changes = np.flatnonzero(raw[1:] != raw[:-1])
            if changes.size:
                first_run = carry + int(changes[0])
                run = raw.size - 2 - int(changes[-1])
                inner = int(np.diff(changes).max()) - 1 if changes.size > 1 else 0
            else:
                first_run = run = carry + raw.size - 1
                inner = 0
            if max(run, first_run, inner) >= self.stuck_samples:
                return False
            self.same_count = run
            self.last_raw = float(raw[-1])
        self.last_value = float(value[-1])
        return True

    def _all_good_small(self, raw: list[float], value: list[float], dt_s: float) -> bool:
        """:meth:`_all_good` over a short block's samples as floats: a
        publisher's 10-sample blocks cost a few numpy calls each otherwise."""
        s = sum(value)
        if s != s or not (self.valid_min <= min(value) and max(value) <= self.valid_max):
            return False  # a NaN (numpy's min would be NaN), or out of range
        r = sum(raw)
        if r != r or not (self.raw_min <= min(raw) and max(raw) <= self.raw_max):
            return False
        if math.isfinite(self.max_rate_per_s):
            lim = self.max_rate_per_s * dt_s
            if len(value) > 1 and max(map(abs, map(operator.sub, value[1:], value))) > lim:
                return False
            if self.last_value == self.last_value and abs(value[0] - self.last_value) > lim:
                return False
        if self.stuck_samples > 0:
            n = len(raw)
            carry = self.same_count + 1 if raw[0] == self.last_raw else 0
            if n > 1 and all(map(operator.ne, raw[1:], raw)):  # the usual case: each sample differs from the last
                first_run, run, inner = carry, 0, 0
            else:
                changes = [i for i in range(n - 1) if raw[i + 1] != raw[i]]
                if changes:
                    first_run = carry + changes[0]
                    run = n - 2 - changes[-1]
                    inner = max(map(operator.sub, changes[1:], changes)) - 1 if len(changes) > 1 else 0
                else:
                    first_run = run = carry + n - 1
                    inner = 0
            if max(run, first_run, inner) >= self.stuck_samples:
                return False
            self.same_count = run
            self.last_raw = raw[-1]
        self.last_value = value[-1]
        return True

    def _stuck(self, raw: FloatArray) -> npt.NDArray[np.uint32]:
        # run lengths of identical raw values, continuing the previous block's run
        n = raw.size
        prev = np.concatenate(([self.last_raw], raw[:-1]))
        idx = np.arange(n)
        last_break = np.maximum.accumulate(np.where(raw != prev, idx, -1))
        run = np.where(last_break < 0, self.same_count + idx + 1, idx - last_break)
        self.same_count = int(run[-1])
        self.last_raw = float(raw[-1])
        out = np.zeros(n, dtype=np.uint32)
        out[run >= self.stuck_samples] = STUCK
        return out
