"""Pass detection, from the controller's
derived state (plus GNSS fixes, axle-height samples, fault events and lost
samples). Pure: the live recorder and ``tlog reindex`` feed the same
:class:`PassTracker` the same messages in the same order and get the same rows.

Detection works on the predicted depth (IID from the linkage position,
corrected for pitch and sinkage), which every recording has whether or not a
depth wheel is fitted:

- engaged: predicted depth at ``engage_fraction`` of the set depth or more
  (``release_fraction`` to stay engaged: hysteresis against noise);
- a pass starts with an engaged run of ``min_engaged_s``; it survives gaps
  (a lift over an obstacle) shorter than ``merge_gap_m`` of travel and ends
  at the first gap longer than that (the headland); a pass shorter than
  ``min_length_m`` is not a pass;
- the boundaries are then moved back to where the linkage began to move: the
  start of the fast drop into work and of the fast lift out of it (the
  implement moves at up to 200 mm/s there, a correction at about 31 mm/s), so
  a pass runs from implement lowered to implement raised, not from the moment
  the tine crossed a threshold.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from processing.passes.summary import (
    _COL,
    Axle,
    PassParams,
    PassResult,
    TrackerCounts,
    summarise,
)

IDLE, CANDIDATE, IN_PASS, GAP = range(4)
#: GNSS fixes and axle blocks kept while no pass is open (minutes of them: the next pass's start is within)
_KEEP_IDLE = 20_000


@dataclass
class _Buffers:
    t: list[int] = field(default_factory=list)
    rows: list[tuple[float, ...]] = field(default_factory=list)
    modes: list[str] = field(default_factory=list)
    dt: list[float] = field(default_factory=list)
    dist: list[float] = field(default_factory=list)


class PassTracker:
    """Feed messages in arrival order; completed passes come back from
    :meth:`derived` (and :meth:`finish` at the end of a recording)."""

    def __init__(self, params: PassParams | None = None) -> None:
        self.p = params or PassParams()
        self.b = _Buffers()
        self._base = 0  #: absolute index of b.t[0]
        self.state = IDLE
        self._run = 0
        self._start = 0
        self._gap = 0
        self._last_t: int | None = None
        self._dist = 0.0
        self._gnss: list[tuple[int, float, float, float, int]] = []  #: t, lat, lon, alt, GGA quality
        self._axle: list[tuple[int, int, Sequence[float], Sequence[float]]] = []
        self._faults: list[tuple[int, str]] = []
        self._missing: list[tuple[int, int]] = []
        self.number = 0
        self.counts = TrackerCounts()
        #: (number it will have, t_ns) of passes confirmed since the caller last emptied this (live events)
        self.started: list[tuple[int, int]] = []

    # inputs ---------------------------------------------------------------

    def gnss(self, t_ns: int, lat_deg: float, lon_deg: float, alt_m: float, fix_quality: int) -> None:
        """A GNSS fix; fixes without a position (quality 0) are counted, not used."""
        if fix_quality <= 0 or not (math.isfinite(lat_deg) and math.isfinite(lon_deg)):
            self.counts.gnss_no_fix += 1
            return
        self.counts.gnss += 1
        self._gnss.append((t_ns, lat_deg, lon_deg, alt_m, fix_quality))
        if self.state == IDLE and len(self._gnss) > _KEEP_IDLE:
            del self._gnss[: _KEEP_IDLE // 2]  # no pass open (or no derived state at all): bounded

    def axle(self, t0_ns: int, period_ns: int, fah_mm: Sequence[float], rah_mm: Sequence[float]) -> None:
        """A block of front and rear axle-height samples (mm) from ``t0_ns``."""
        if len(fah_mm) and len(fah_mm) == len(rah_mm):
            self._axle.append((t0_ns, period_ns, fah_mm, rah_mm))
            if self.state == IDLE and len(self._axle) > _KEEP_IDLE:
                del self._axle[: _KEEP_IDLE // 2]

    def fault(self, t_ns: int, name: str) -> None:
        """A fault raised at ``t_ns`` on input ``name``."""
        self._faults.append((t_ns, name))

    def missing(self, t_ns: int, samples: int) -> None:
        """``samples`` samples lost just before ``t_ns`` (a sequence gap)."""
        self._missing.append((t_ns, samples))

    def derived(self, t_ns: int, values: tuple[float, ...], work_mode: str) -> list[PassResult]:
        """One derived state (``values`` in DERIVED_FIELDS order)."""
        b, p = self.b, self.p
        if self._last_t is not None and t_ns <= self._last_t:
            self.counts.out_of_order += 1
            return []
        self.counts.derived += 1
        dt = 0.0 if self._last_t is None else min((t_ns - self._last_t) / 1e9, p.max_dt_s)
        self._last_t = t_ns
        v = values[_COL["speed_m_s"]]
        if v == v:
            self._dist += v * dt
        b.t.append(t_ns)
        b.rows.append(values)
        b.modes.append(work_mode)
        b.dt.append(dt)
        b.dist.append(self._dist)
        k = self._base + len(b.t) - 1
        iid, sd = values[_COL["iid_mm"]], values[_COL["set_depth_mm"]]
        on = iid >= p.engage_fraction * sd
        stay = iid >= p.release_fraction * sd
        out: list[PassResult] = []
        st = self.state
        if st == IDLE:
            if on:
                self.state, self._run = CANDIDATE, k
        elif st == CANDIDATE:
            if not stay:
                self.state = IDLE
            elif t_ns - self._t(self._run) >= p.min_engaged_s * 1e9:
                self.state, self._start = IN_PASS, self._run
                self.started.append((self.number + 1, self._t(self._run)))
        elif st == IN_PASS:
            if not stay:
                self.state, self._gap = GAP, k
        elif on:
            self.state = IN_PASS  # back in work within the merge distance: the same pass
        elif self._dist - self._d(self._gap - 1) > p.merge_gap_m:
            r = self._close(self._start, self._gap, "raised")
            if r is not None:
                out.append(r)
            self.state = IDLE
        if self.state == IDLE and len(b.t) > 4096:
            self._trim(self._base + len(b.t) - 2048)
        return out

    def finish(self) -> list[PassResult]:
        """The end of the recording: a pass still open ends here."""
        out: list[PassResult] = []
        if self.state in (IN_PASS, GAP):
            end = self._gap if self.state == GAP else self._base + len(self.b.t)
            r = self._close(self._start, end, "raised" if self.state == GAP else "recording_end")
            if r is not None:
                out.append(r)
        self.state = IDLE
        return out

    # internals ---------------------------------------------------------------

    def _t(self, k: int) -> int:
        return self.b.t[k - self._base]

    def _d(self, k: int) -> float:
        i = k - self._base
        return self.b.dist[i] if i >= 0 else 0.0

    def _trim(self, keep_from: int) -> None:
        i = keep_from - self._base
        if i <= 0:
            return
        b = self.b
        del b.t[:i], b.rows[:i], b.modes[:i], b.dt[:i], b.dist[:i]
        self._base = keep_from
        t_keep = b.t[0] - 10_000_000_000 if b.t else 0
        self._gnss = [g for g in self._gnss if g[0] >= t_keep]
        self._axle = [a for a in self._axle if a[0] + a[1] * len(a[2]) >= t_keep]
        self._faults = [f for f in self._faults if f[0] >= t_keep]
        self._missing = [m for m in self._missing if m[0] >= t_keep]

    def _close(self, start: int, gap: int, ended_by: str) -> PassResult | None:
        """The pass from abs index ``start`` to the sample before ``gap``."""
        b, p = self.b, self.p
        lo, hi = start - self._base, gap - self._base  # [lo, hi) in the buffers
        # with the first sample out of work, where there is one: the lift's edge is found back from it
        t = np.asarray(b.t[: hi + 1], dtype=np.int64)
        depth = np.asarray([r[_COL["iid_mm"]] for r in b.rows[: hi + 1]], dtype=np.float64)
        first, last = _edges(t, depth, lo, hi - 1, p)
        result = None
        if last > first:
            sl = slice(first, last + 1)
            cols = np.asarray(b.rows[sl], dtype=np.float64)
            dt = np.asarray(b.dt[sl], dtype=np.float64)
            dt[0] = 0.0  # the interval before the first sample is not in the pass
            summary, cells = summarise(
                t[sl],
                {n: cols[:, i] for n, i in _COL.items()},
                dt,
                b.modes[sl],
                self._gnss_arrays(),
                self._axle_arrays(int(t[first]), int(t[last])),
                self._faults,
                self._missing,
                p,
                self.number + 1,
                ended_by,
            )
            if summary.distance_m >= p.min_length_m:
                self.number += 1
                result = PassResult(summary, cells)
            else:
                self.counts.short_runs += 1
        else:
            self.counts.short_runs += 1
        self._trim(gap)
        return result

    def _axle_arrays(self, t0: int, t1: int) -> Axle:
        """The axle-height samples from ``t0`` - 1 s to ``t1``, as (t_ns, fah_mm, rah_mm) arrays in time order."""
        blocks = [a for a in self._axle if a[0] <= t1 and a[0] + a[1] * len(a[2]) >= t0 - 1_000_000_000]
        if not blocks:
            z = np.zeros(0)
            return np.zeros(0, dtype=np.int64), z, z
        t = np.concatenate([a[0] + a[1] * np.arange(len(a[2]), dtype=np.int64) for a in blocks])
        fah = np.fromiter((v for a in blocks for v in a[2]), dtype=np.float64, count=t.size)
        rah = np.fromiter((v for a in blocks for v in a[3]), dtype=np.float64, count=t.size)
        order = np.argsort(t, kind="stable")
        return t[order], fah[order], rah[order]

    def _gnss_arrays(self) -> np.ndarray:
        if not self._gnss:
            return np.zeros((0, 5))
        return np.asarray(self._gnss, dtype=np.float64)


def _edges(t: np.ndarray, depth: np.ndarray, lo: int, hi: int, p: PassParams) -> tuple[int, int]:
    """Move a pass's first and last index (into ``t``) back to where the
    linkage began its fast drop into work and its fast lift out of it."""
    n = t.size
    if n < 3:
        return lo, hi
    period = float(np.median(np.diff(t[max(0, lo - 50) : min(n, hi + 2)])))
    bl = max(1, round(p.edge_baseline_s * 1e9 / max(period, 1.0)))
    fall = p.edge_rate_mm_s * bl * period / 1e9  # mm over the baseline
    k = lo
    while k - bl >= 0 and depth[k] - depth[k - bl] > fall:
        k -= 1
    first = max(0, k - bl // 2) if k != lo else lo
    end = min(hi + 1, n - 1)  # the first sample out of work, if there is one
    k = end
    while k - bl > first and depth[k - bl] - depth[k] > fall:
        k -= 1
    last = max(first, k - bl // 2) if k != end else hi
    return first, last
