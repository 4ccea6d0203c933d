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
from collections import deque
from collections.abc import Sequence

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
#: derived rows kept while no pass is open (about 80 s at 50 Hz: a pass's start is found within them)
_KEEP_IDLE_ROWS = 4096
#: GNSS fixes and axle samples kept while no pass is open and no derived state trims them
_KEEP_IDLE_FIXES = 20_000
_KEEP_IDLE_AXLE = 200_000
#: GNSS fixes and axle samples are kept from this long before the oldest derived row kept (ns)
_KEEP_BEFORE_NS = 10_000_000_000
_MIN_CAP = 1024


class _Rows:
    """The derived rows since the oldest one still needed, in numpy arrays
    (about 150 bytes a row, against 570 as a tuple of floats): grown by
    doubling, shrunk again when a trim leaves them mostly empty."""

    def __init__(self, width: int) -> None:
        self.width = width
        self.n = 0
        self.t = np.empty(_MIN_CAP, dtype=np.int64)
        self.v = np.empty((_MIN_CAP, width), dtype=np.float64)
        self.dt = np.empty(_MIN_CAP, dtype=np.float64)
        self.dist = np.empty(_MIN_CAP, dtype=np.float64)
        self.modes: list[str] = []

    def __len__(self) -> int:
        return self.n

    def _resize(self, cap: int, start: int = 0) -> None:
        n = self.n - start
        t, v, dt, dist = self.t, self.v, self.dt, self.dist
        self.t = np.empty(cap, dtype=np.int64)
        self.v = np.empty((cap, self.width), dtype=np.float64)
        self.dt = np.empty(cap, dtype=np.float64)
        self.dist = np.empty(cap, dtype=np.float64)
        end = self.n
        self.t[:n], self.v[:n] = t[start:end], v[start:end]
        self.dt[:n], self.dist[:n] = dt[start:end], dist[start:end]

    def append(self, t_ns: int, values: Sequence[float], mode: str, dt_s: float, dist_m: float) -> None:
        i = self.n
        if i == self.t.size:
            self._resize(2 * i)
        self.t[i] = t_ns
        self.v[i] = values
        self.dt[i] = dt_s
        self.dist[i] = dist_m
        self.modes.append(mode)
        self.n = i + 1

    def drop(self, i: int) -> None:
        """Forget the first ``i`` rows."""
        if i <= 0:
            return
        i = min(i, self.n)
        left = self.n - i
        cap = self.t.size
        while cap > _MIN_CAP and left * 4 <= cap:
            cap //= 2
        if cap != self.t.size:
            self._resize(cap, i)
        else:
            self.t[:left], self.v[:left] = self.t[i : self.n], self.v[i : self.n]
            self.dt[:left], self.dist[:left] = self.dt[i : self.n], self.dist[i : self.n]
        del self.modes[:i]
        self.n = left


class _AxleSamples:
    """Axle-height samples (t_ns, front mm, rear mm) in numpy arrays, 16 bytes
    a sample. The values are float32, as the messages carry them."""

    def __init__(self) -> None:
        self.n = 0
        self.t = np.empty(_MIN_CAP, dtype=np.int64)
        self.fah = np.empty(_MIN_CAP, dtype=np.float32)
        self.rah = np.empty(_MIN_CAP, dtype=np.float32)

    def __len__(self) -> int:
        return self.n

    def _resize(self, cap: int, keep: np.ndarray | slice) -> None:
        t, f, r = self.t[: self.n][keep], self.fah[: self.n][keep], self.rah[: self.n][keep]
        n = t.size
        self.t = np.empty(cap, dtype=np.int64)
        self.fah = np.empty(cap, dtype=np.float32)
        self.rah = np.empty(cap, dtype=np.float32)
        self.t[:n], self.fah[:n], self.rah[:n] = t, f, r
        self.n = n

    def add(self, t0_ns: int, period_ns: int, fah_mm: Sequence[float], rah_mm: Sequence[float]) -> None:
        k = len(fah_mm)
        i = self.n
        if i + k > self.t.size:
            cap = self.t.size
            while cap < i + k:
                cap *= 2
            self._resize(cap, slice(None))
        self.t[i : i + k] = t0_ns + period_ns * np.arange(k, dtype=np.int64)
        self.fah[i : i + k] = fah_mm
        self.rah[i : i + k] = rah_mm
        self.n = i + k

    def keep(self, mask: np.ndarray) -> None:
        """Keep the samples where ``mask`` (over the first ``n``) is true."""
        left = int(mask.sum())
        cap = self.t.size
        while cap > _MIN_CAP and left * 4 <= cap:
            cap //= 2
        self._resize(cap, mask)

    def between(self, t0_ns: int, t1_ns: int) -> Axle:
        """The samples from ``t0_ns`` to ``t1_ns``, in time order, as float64."""
        t = self.t[: self.n]
        m = (t >= t0_ns) & (t <= t1_ns)
        ts = t[m]
        order = np.argsort(ts, kind="stable")
        fah = self.fah[: self.n][m][order].astype(np.float64)
        return ts[order], fah, self.rah[: self.n][m][order].astype(np.float64)


class PassTracker:
    """Feed messages in arrival order; completed passes come back from
    :meth:`derived` (and :meth:`finish` at the end of a recording).

    Memory is bounded in every state: while no pass is open a few thousand
    derived rows (and the GNSS fixes and axle samples from 10 s before them);
    during a pass its rows, fixes and axle samples, a pass lasting at most
    ``max_pass_s``; a gap ends after ``merge_gap_m`` of travel or
    ``gap_standstill_s`` without travel, whichever comes first."""

    def __init__(self, params: PassParams | None = None) -> None:
        self.p = params or PassParams()
        self.b = _Rows(len(_COL))
        self._base = 0  #: absolute index of the first row kept
        self.state = IDLE
        self._run = 0
        self._start = 0
        self._gap = 0
        self._still_since = 0  #: sample time since which the tractor has not travelled, in a gap
        self._last_t: int | None = None
        self._dist = 0.0
        self._gnss: list[tuple[int, float, float, float, int]] = []  #: t, lat, lon, alt, GGA quality
        self._axle = _AxleSamples()
        self._faults: list[tuple[int, str]] = []
        self._missing: list[tuple[int, int]] = []
        self.number = 0
        self.counts = TrackerCounts()
        #: (number it will have, t_ns) of passes confirmed since the caller last emptied this (live events)
        self.started: deque[tuple[int, int]] = deque(maxlen=64)

    # inputs ---------------------------------------------------------------

    def gnss(self, t_ns: int, lat_deg: float, lon_deg: float, alt_m: float, fix_quality: int) -> None:
        """A GNSS fix; fixes without a position (quality 0) are counted, not used."""
        if fix_quality <= 0 or not (math.isfinite(lat_deg) and math.isfinite(lon_deg)):
            self.counts.gnss_no_fix += 1
            return
        self.counts.gnss += 1
        self._gnss.append((t_ns, lat_deg, lon_deg, alt_m, fix_quality))
        if self.state == IDLE and len(self._gnss) > _KEEP_IDLE_FIXES:
            del self._gnss[: _KEEP_IDLE_FIXES // 2]  # no pass open (or no derived state at all): bounded

    def axle(self, t0_ns: int, period_ns: int, fah_mm: Sequence[float], rah_mm: Sequence[float]) -> None:
        """A block of front and rear axle-height samples (mm) from ``t0_ns``."""
        if len(fah_mm) and len(fah_mm) == len(rah_mm):
            ax = self._axle
            ax.add(t0_ns, period_ns, fah_mm, rah_mm)
            if self.state == IDLE and len(ax) > _KEEP_IDLE_AXLE:
                ax.keep(np.arange(ax.n) >= ax.n - _KEEP_IDLE_AXLE // 2)

    def fault(self, t_ns: int, name: str) -> None:
        """A fault raised at ``t_ns`` on input ``name``."""
        self._faults.append((t_ns, name))
        if self.state == IDLE and len(self._faults) > _KEEP_IDLE_FIXES:
            del self._faults[: _KEEP_IDLE_FIXES // 2]

    def missing(self, t_ns: int, samples: int) -> None:
        """``samples`` samples lost just before ``t_ns`` (a sequence gap)."""
        self._missing.append((t_ns, samples))
        if self.state == IDLE and len(self._missing) > _KEEP_IDLE_FIXES:
            del self._missing[: _KEEP_IDLE_FIXES // 2]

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
        b.append(t_ns, values, work_mode, dt, self._dist)
        k = self._base + len(b) - 1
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
                self.state, self._gap, self._still_since = GAP, k, t_ns
            elif t_ns - self._t(self._start) >= p.max_pass_s * 1e9:
                # a pass this long is cut here (memory stays bounded) and the next one starts at once
                r = self._close(self._start, k, "max_duration")
                if r is not None:
                    out.append(r)
                self._start = k
                self.started.append((self.number + 1, t_ns))
        elif on:
            self.state = IN_PASS  # back in work within the merge distance: the same pass
        else:
            if v == v and v >= p.standstill_m_s:
                self._still_since = t_ns
            if (
                self._dist - self._d(self._gap - 1) > p.merge_gap_m
                or t_ns - self._still_since >= p.gap_standstill_s * 1e9
            ):
                r = self._close(self._start, self._gap, "raised")
                if r is not None:
                    out.append(r)
                self.state = IDLE
        if self.state == IDLE and len(b) > _KEEP_IDLE_ROWS:
            self._trim(self._base + len(b) - _KEEP_IDLE_ROWS // 2)
        return out

    def finish(self) -> list[PassResult]:
        """The end of the recording: a pass still open ends here."""
        out: list[PassResult] = []
        if self.state in (IN_PASS, GAP):
            end = self._gap if self.state == GAP else self._base + len(self.b)
            r = self._close(self._start, end, "raised" if self.state == GAP else "recording_end")
            if r is not None:
                out.append(r)
        self.state = IDLE
        return out

    def buffered(self) -> dict[str, int]:
        """How much each buffer holds now (derived rows, GNSS fixes, axle samples, faults, gaps)."""
        return {
            "derived": len(self.b),
            "gnss": len(self._gnss),
            "axle": len(self._axle),
            "faults": len(self._faults),
            "missing": len(self._missing),
        }

    # internals ---------------------------------------------------------------

    def _t(self, k: int) -> int:
        return int(self.b.t[k - self._base])

    def _d(self, k: int) -> float:
        i = k - self._base
        return float(self.b.dist[i]) if i >= 0 else 0.0

    def _trim(self, keep_from: int) -> None:
        i = keep_from - self._base
        if i <= 0:
            return
        b = self.b
        b.drop(i)
        self._base = keep_from
        t_keep = int(b.t[0]) - _KEEP_BEFORE_NS if len(b) else (self._last_t or 0) - _KEEP_BEFORE_NS
        self._gnss = [g for g in self._gnss if g[0] >= t_keep]
        ax = self._axle
        if ax.n:
            ax.keep(ax.t[: ax.n] >= t_keep)
        self._faults = [f for f in self._faults if f[0] >= t_keep]
        self._missing = [m for m in self._missing if m[0] >= t_keep]

    def _close(self, start: int, gap: int, ended_by: str) -> PassResult | None:
        """The pass from abs index ``start`` to the sample before ``gap``."""
        b, p = self.b, self.p
        lo, hi = start - self._base, gap - self._base  # [lo, hi) in the buffers
        # with the first sample out of work, where there is one: the lift's edge is found back from it
        t = b.t[: min(hi + 1, b.n)].copy()
        depth = b.v[: t.size, _COL["iid_mm"]].copy()
        first, last = _edges(t, depth, lo, hi - 1, p)
        result = None
        if last > first:
            sl = slice(first, last + 1)
            cols = b.v[sl]
            dt = b.dt[sl].copy()
            dt[0] = 0.0  # the interval before the first sample is not in the pass
            summary, cells = summarise(
                t[sl],
                {n: cols[:, i].copy() for n, i in _COL.items()},
                dt,
                b.modes[sl],
                self._gnss_arrays(),
                self._axle.between(int(t[first]) - 1_000_000_000, int(t[last])),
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
