"""Which work samples go into a map, and why the others do not.

Each sample is kept or dropped for the first of these reasons that applies,
in this order (:class:`CleaningRules` holds the numbers):

1. ``not_in_pass``: outside any pass (headland, transport);
2. ``fault``: a fault was active on any input (the controller's active faults);
3. ``edge``: the lowering or lifting edge of a pass: before the depth first
   reaches ``edge_fraction`` of the pass's median depth, or after it last is
   (the study's plot statistics are of the steady state between);
4. ``turn``: the heading changing faster than ``max_yaw_rate_deg_s`` (a
   30 m radius at 5 km/h turns at 2.7 deg/s: a pass is straight);
5. ``speed_outlier``: slower than ``min_speed_m_s`` or further than
   ``speed_mad_k`` robust standard deviations (1.4826 x median absolute
   deviation, at least ``min_speed_sd_m_s``) from the median speed of its
   pass's kept samples (a pass driven faster is no outlier: the index is
   normalised for speed; a stop or a lurch within a pass is);
6. ``non_rtk`` (only when ``rtk_only``): a GNSS fix other than RTK fixed
   (GGA quality 4; ``accept_rtk_float`` lets quality 5 through);
7. ``no_value``: the mapped value is missing (no depth, no draught);
8. ``trim_3sd``: then, iteratively (as CSIRO PAT cleans yield data), values
   beyond ``trim_sd`` standard deviations until none is. With ``local_trim``
   (the default) a value is judged by its departure from the mean of the
   kept samples of its own stretch of ``trim_stretch_m`` of the pass, against
   the standard deviation of all those departures: a spike is trimmed, a
   compacted patch (the thing the map is for) is not. Without it, by its
   departure from the field's mean, as PAT does.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from processing._num import FloatArray

REASONS = ("kept", "not_in_pass", "fault", "edge", "turn", "speed_outlier", "non_rtk", "no_value", "trim_3sd")
CODE = {r: i for i, r in enumerate(REASONS)}


@dataclass(frozen=True)
class CleaningRules:
    """The numbers behind each cleaning rule."""

    edge_fraction: float = 0.85
    max_yaw_rate_deg_s: float = 4.0
    min_speed_m_s: float = 0.3
    speed_mad_k: float = 4.0
    min_speed_sd_m_s: float = 0.05
    rtk_only: bool = False
    accept_rtk_float: bool = False
    trim_sd: float = 3.0
    trim_max_rounds: int = 10
    local_trim: bool = True
    trim_stretch_m: float = 5.0

    def describe(self) -> str:
        rtk = "off"
        if self.rtk_only:
            rtk = "RTK fixed" + (" or float" if self.accept_rtk_float else "") + " only"
        return (
            f"dropped in order: outside passes; active faults; pass edges (depth < {self.edge_fraction:g} x the "
            f"pass's median at its ends); turns (|yaw rate| > {self.max_yaw_rate_deg_s:g} deg/s); speed outliers "
            f"(< {self.min_speed_m_s:g} m/s or > {self.speed_mad_k:g} robust SD from the pass's median speed); "
            f"non-RTK: {rtk}; missing values; then trimmed iteratively at +-{self.trim_sd:g} SD of "
            + (
                f"the departures from the mean of each {self.trim_stretch_m:g} m stretch"
                if self.local_trim
                else "the field's values"
            )
        )


@dataclass(frozen=True)
class CleaningReport:
    """How many samples each rule removed, and the rules."""

    counts: dict[str, int]
    rules: str

    @property
    def kept(self) -> int:
        return self.counts["kept"]

    @property
    def total(self) -> int:
        return sum(self.counts.values())

    def describe(self) -> str:
        removed = ", ".join(f"{k} {v}" for k, v in self.counts.items() if k != "kept" and v)
        return f"kept {self.kept} of {self.total} samples" + (f"; removed: {removed}" if removed else "")


def _runs(labels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Start and end (exclusive) of each run of equal labels."""
    if not labels.size:
        z = np.zeros(0, dtype=np.int64)
        return z, z
    b = np.flatnonzero(labels[1:] != labels[:-1]) + 1
    return np.concatenate(([0], b)), np.concatenate((b, [labels.size]))


def steady_state(pass_id: np.ndarray, depth_mm: FloatArray, edge_fraction: float = 0.85) -> np.ndarray:
    """True for the samples of each pass between its lowering and lifting
    edges: from the first sample at ``edge_fraction`` of the pass's median
    depth or deeper to the last such sample. ``pass_id`` < 0 is no pass."""
    pid = np.asarray(pass_id)
    d = np.asarray(depth_mm, dtype=np.float64)
    out = np.zeros(pid.size, dtype=bool)
    starts, ends = _runs(pid)
    for s, e in zip(starts.tolist(), ends.tolist(), strict=True):
        if pid[s] < 0:
            continue
        seg = d[s:e]
        fin = seg[np.isfinite(seg)]
        if not fin.size:
            continue
        deep = np.flatnonzero(seg >= edge_fraction * float(np.median(fin)))
        if deep.size:
            out[s + int(deep[0]) : s + int(deep[-1]) + 1] = True
    return out


def clean(
    pass_id: np.ndarray,
    depth_mm: FloatArray,
    faulted: np.ndarray,
    yaw_rate_deg_s: FloatArray,
    speed_m_s: FloatArray,
    fix_quality: np.ndarray,
    rules: CleaningRules = CleaningRules(),
) -> np.ndarray:
    """The reason code (:data:`CODE`) of each sample; 0 is kept. Rules 1-6;
    :func:`drop_missing` and :func:`trim` add the others."""
    pid = np.asarray(pass_id)
    n = pid.size
    code = np.zeros(n, dtype=np.int8)

    def mark(cond: np.ndarray, reason: str) -> None:
        code[(code == 0) & cond] = CODE[reason]

    mark(pid < 0, "not_in_pass")
    mark(np.asarray(faulted, dtype=bool), "fault")
    mark(~steady_state(pid, depth_mm, rules.edge_fraction), "edge")
    yaw = np.asarray(yaw_rate_deg_s, dtype=np.float64)
    mark(np.isfinite(yaw) & (np.abs(yaw) > rules.max_yaw_rate_deg_s), "turn")
    v = np.asarray(speed_m_s, dtype=np.float64)
    slow = ~(v >= rules.min_speed_m_s)
    far = np.zeros(n, dtype=bool)
    starts, ends = _runs(pid)
    for a, b in zip(starts.tolist(), ends.tolist(), strict=True):
        if pid[a] < 0:
            continue
        seg = v[a:b]
        pool = seg[(code[a:b] == 0) & ~slow[a:b]]
        if pool.size:
            med = float(np.median(pool))
            mad = 1.4826 * float(np.median(np.abs(pool - med)))
            far[a:b] = np.abs(seg - med) > rules.speed_mad_k * max(mad, rules.min_speed_sd_m_s)
    mark(slow | far, "speed_outlier")
    if rules.rtk_only:
        q = np.asarray(fix_quality)
        ok = (q == 4) | ((q == 5) & rules.accept_rtk_float)
        mark(~ok, "non_rtk")
    return code


def drop_missing(code: np.ndarray, value: FloatArray) -> np.ndarray:
    """Mark the kept samples whose value is not finite as ``no_value``."""
    out = code.copy()
    out[(out == 0) & ~np.isfinite(np.asarray(value, dtype=np.float64))] = CODE["no_value"]
    return out


def trim(
    code: np.ndarray, value: FloatArray, rules: CleaningRules = CleaningRules(), stretch: np.ndarray | None = None
) -> np.ndarray:
    """Trim the kept samples iteratively at +-``trim_sd`` SD (``trim_3sd``);
    ``stretch`` (a label per sample, e.g. its 5 m cell) for the local trim."""
    out = drop_missing(code, value)
    v = np.asarray(value, dtype=np.float64)
    local = rules.local_trim and stretch is not None
    lab = np.asarray(stretch, dtype=np.int64) if local and stretch is not None else np.zeros(v.size, dtype=np.int64)
    lab = np.where(lab >= 0, lab, 0)
    size = int(lab.max()) + 1 if lab.size else 0
    for _ in range(rules.trim_max_rounds):
        kept = out == 0
        if kept.sum() < 3:
            break
        cnt = np.bincount(lab[kept], minlength=size).astype(np.float64)
        sm = np.bincount(lab[kept], v[kept], minlength=size)
        ref = np.where(cnt > 0, sm / np.where(cnt > 0, cnt, 1.0), np.nan)
        dev = v - ref[lab]
        s = float(np.std(dev[kept], ddof=1))
        if not math.isfinite(s) or s <= 0:
            break
        far = kept & (np.abs(dev) > rules.trim_sd * s)
        if not far.any():
            break
        out[far] = CODE["trim_3sd"]
    return out


def report(code: np.ndarray, rules: CleaningRules = CleaningRules()) -> CleaningReport:
    """Counts per reason, every reason listed (zeros included)."""
    counts = np.bincount(np.asarray(code, dtype=np.int64), minlength=len(REASONS))
    return CleaningReport({r: int(counts[i]) for i, r in enumerate(REASONS)}, rules.describe())
