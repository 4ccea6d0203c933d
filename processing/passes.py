"""Passes: detection, per-pass summaries and map cells, from the controller's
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

Integrals (distance, fuel, drawbar energy) take each derived value as the
mean over the interval since the previous one (that is what the controller
publishes), intervals longer than ``max_dt_s`` clipped to it. Standard
deviations are sample standard deviations (ddof = 1), as the study tabulated.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, field, fields

import numpy as np

from processing._num import Num
from processing.control import band_mm

#: derived-state values the tracker keeps, in this order
DERIVED_FIELDS = (
    "fx_kn", "fy_kn", "dzf_kn", "dzr_kn", "pitch_deg", "sinkage_mm", "aid_mm", "iid_mm", "depth_mm",
    "slip_front", "slip_rear", "dbp_kw", "pde", "fuel_l_h", "speed_m_s", "set_depth_mm",
)  # fmt: skip
#: the study's per-plot statistics: mean, max, min and standard deviation of each
STUDY_FIELDS = ("dzr_kn", "dzf_kn", "aid_mm", "iid_mm", "fx_kn", "fy_kn")
_COL = {n: i for i, n in enumerate(DERIVED_FIELDS)}

IDLE, CANDIDATE, IN_PASS, GAP = range(4)
#: GNSS fixes and axle blocks kept while no pass is open (minutes of them: the next pass's start is within)
_KEEP_IDLE = 20_000
#: axle-height samples: (t_ns, front mm, rear mm), in time order
Axle = tuple[np.ndarray, np.ndarray, np.ndarray]


@dataclass(frozen=True)
class PassParams:
    """How passes are found and cut into cells."""

    width_m: float = 3.3
    cell_m: float = 5.0
    reference_depth_mm: float = 400.0
    engage_fraction: float = 0.5
    release_fraction: float = 0.4
    min_engaged_s: float = 1.0
    merge_gap_m: float = 15.0
    min_length_m: float = 20.0
    edge_rate_mm_s: float = 80.0
    edge_baseline_s: float = 0.1
    max_dt_s: float = 0.5


@dataclass
class PassSummary:
    """One pass, as stored (NaN where a value cannot be had)."""

    number: int
    t_start_ns: int
    t_end_ns: int
    duration_s: float
    distance_m: float
    area_ha: float
    speed_mean_m_s: float
    start_lat_deg: float
    start_lon_deg: float
    start_alt_m: float
    end_lat_deg: float
    end_lon_deg: float
    end_alt_m: float
    gnss_fixes: int
    dzr_kn_mean: float
    dzr_kn_max: float
    dzr_kn_min: float
    dzr_kn_std: float
    dzf_kn_mean: float
    dzf_kn_max: float
    dzf_kn_min: float
    dzf_kn_std: float
    aid_mm_mean: float
    aid_mm_max: float
    aid_mm_min: float
    aid_mm_std: float
    iid_mm_mean: float
    iid_mm_max: float
    iid_mm_min: float
    iid_mm_std: float
    fx_kn_mean: float
    fx_kn_max: float
    fx_kn_min: float
    fx_kn_std: float
    fy_kn_mean: float
    fy_kn_max: float
    fy_kn_min: float
    fy_kn_std: float
    depth_mm_mean: float
    slip_front_mean: float
    slip_rear_mean: float
    fuel_l: float
    fuel_l_ha: float
    drawbar_energy_kwh: float
    drawbar_kwh_l: float
    dbp_kw_mean: float
    pde_mean: float
    work_rate_ha_h: float
    specific_draught_kn_m: float
    soil_resistance_kn: float
    work_mode: str
    set_depth_mm: float
    in_band_share: float
    faults: int
    fault_names: str
    samples_missing: int
    samples: int
    ended_by: str  #: "raised" (headland) or "recording_end"
    cell_m: float


@dataclass
class Cell:
    """A stretch of ``cell_m`` of travel in a pass (the last one may be shorter)."""

    index: int
    t_start_ns: int
    t_end_ns: int
    along_m: float
    length_m: float
    lat0_deg: float
    lon0_deg: float
    lat1_deg: float
    lon1_deg: float
    alt_m: float
    draught_kn: float
    depth_mm: float
    depth_error_mm: float
    specific_draught_kn_m: float
    soil_resistance_kn: float
    slip_front: float
    slip_rear: float
    fuel_l_ha: float
    pitch_deg: float
    sinkage_mm: float
    roughness_mm: float
    samples: int


SUMMARY_FIELDS = tuple(f.name for f in fields(PassSummary))
CELL_FIELDS = tuple(f.name for f in fields(Cell))


@dataclass
class PassResult:
    summary: PassSummary
    cells: list[Cell]


@dataclass
class TrackerCounts:
    """What the tracker saw and set aside."""

    derived: int = 0
    out_of_order: int = 0
    short_runs: int = 0
    gnss: int = 0
    gnss_no_fix: int = 0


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
        self._gnss: list[tuple[int, float, float, float]] = []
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
        self._gnss.append((t_ns, lat_deg, lon_deg, alt_m))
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
            return np.zeros((0, 4))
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


def _nanstats(a: np.ndarray) -> tuple[float, float, float, float]:
    """mean, max, min and sample std of the finite values (NaN when none)."""
    f = a[np.isfinite(a)]
    if not f.size:
        return math.nan, math.nan, math.nan, math.nan
    std = float(np.std(f, ddof=1)) if f.size > 1 else math.nan
    return float(np.mean(f)), float(np.max(f)), float(np.min(f)), std


def _nanmean(a: np.ndarray) -> float:
    f = a[np.isfinite(a)]
    return float(np.mean(f)) if f.size else math.nan


def _integral(v: np.ndarray, dt: np.ndarray) -> float:
    """Sum of value x interval over the finite values."""
    m = np.isfinite(v)
    return float(np.sum(v[m] * dt[m]))


def _div(a: float, b: float) -> float:
    return a / b if b and math.isfinite(b) and abs(b) > 1e-12 else math.nan


def soil_resistance_kn(draught_kn: Num, depth_mm: Num, reference_depth_mm: float) -> Num:
    """Draught scaled to the reference depth by the square law (kN): the
    soil-resistance index, comparable across depths. NaN at depths under
    50 mm, where the square law says nothing useful."""
    d = np.asarray(depth_mm, dtype=np.float64)
    r = np.where(
        d >= 50.0, np.asarray(draught_kn, dtype=np.float64) * (reference_depth_mm / np.maximum(d, 50.0)) ** 2, np.nan
    )
    return float(r) if r.ndim == 0 else r


def _resistance(fx: np.ndarray, depth: np.ndarray, set_depth: np.ndarray, p: PassParams) -> float:
    """Mean soil-resistance index over the samples at work depth (the
    predicted depth at ``engage_fraction`` of the set depth or more); NaN when
    fewer than half the samples are."""
    at_work = np.isfinite(fx) & np.isfinite(depth) & (depth >= p.engage_fraction * set_depth)
    if not fx.size or at_work.sum() * 2 < fx.size:
        return math.nan
    return _nanmean(np.asarray(soil_resistance_kn(fx[at_work], depth[at_work], p.reference_depth_mm)))


def _position(g: np.ndarray, t_ns: float) -> tuple[float, float, float]:
    """GNSS position (lat, lon, alt) at ``t_ns``, interpolated; NaN outside the fixes' span by more than 2 s."""
    if not g.shape[0] or t_ns < g[0, 0] - 2e9 or t_ns > g[-1, 0] + 2e9:
        return math.nan, math.nan, math.nan
    return (
        float(np.interp(t_ns, g[:, 0], g[:, 1])),
        float(np.interp(t_ns, g[:, 0], g[:, 2])),
        float(np.interp(t_ns, g[:, 0], g[:, 3])),
    )


def _roughness(axle: Axle, t0: int, t1: int) -> float:
    """RMS departure of the axle-height samples in [t0, t1] from their
    straight-line trend (mm), front and rear averaged."""
    ta, fah, rah = axle
    a, b = int(np.searchsorted(ta, t0, "left")), int(np.searchsorted(ta, t1, "right"))
    if b - a < 3:
        return math.nan
    x_s = (ta[a:b] - t0) / 1e9
    out = []
    for y in (fah[a:b], rah[a:b]):
        m = np.isfinite(y)
        if m.sum() < 3:
            continue
        x, yy = x_s[m], y[m]
        coef = np.polyfit(x, yy, 1)
        out.append(float(np.sqrt(np.mean((yy - np.polyval(coef, x)) ** 2))))
    return float(np.mean(out)) if out else math.nan


def summarise(
    t: np.ndarray,
    c: dict[str, np.ndarray],
    dt: np.ndarray,
    modes: list[str],
    gnss: np.ndarray,
    axle: Axle,
    faults: list[tuple[int, str]],
    missing: list[tuple[int, int]],
    p: PassParams,
    number: int,
    ended_by: str,
) -> tuple[PassSummary, list[Cell]]:
    """A pass's summary and cells from its derived samples ``t``/``c`` (each
    the mean over the ``dt`` seconds before it) and the other inputs."""
    t0, t1 = int(t[0]), int(t[-1])
    speed = c["speed_m_s"]
    dist_each = np.where(np.isfinite(speed), speed, 0.0) * dt
    distance = float(np.sum(dist_each))
    duration = (t1 - t0) / 1e9
    area = distance * p.width_m / 10_000.0
    fuel = _integral(c["fuel_l_h"], dt) / 3600.0
    energy = _integral(c["dbp_kw"], dt) / 3600.0
    if gnss.shape[0]:
        gi = gnss[(gnss[:, 0] >= t0) & (gnss[:, 0] <= t1)]
    else:
        gi = gnss
    s_lat, s_lon, s_alt = _position(gnss, t0)
    e_lat, e_lon, e_alt = _position(gnss, t1)
    stats: dict[str, float] = {}
    for n in STUDY_FIELDS:
        mean, mx, mn, sd = _nanstats(c[n])
        stats.update({f"{n}_mean": mean, f"{n}_max": mx, f"{n}_min": mn, f"{n}_std": sd})
    mode = Counter(modes).most_common(1)[0][0] if modes else ""
    sds = c["set_depth_mm"]
    finite_sd = sds[np.isfinite(sds)].tolist()
    set_depth = float(Counter(finite_sd).most_common(1)[0][0]) if finite_sd else math.nan
    inside = np.zeros(t.size, dtype=bool)
    depth = c["depth_mm"]
    for m_name in set(modes):
        sel = np.asarray([m == m_name for m in modes])
        for sd_v in np.unique(sds[sel & np.isfinite(sds)]):
            try:
                blo, bhi = band_mm(m_name, float(sd_v))
            except ValueError:
                continue
            s2 = sel & (sds == sd_v)
            inside[s2] = (depth[s2] >= blo) & (depth[s2] <= bhi)
    fx_mean, depth_mean = stats["fx_kn_mean"], _nanmean(depth)
    fault_list = sorted({n for ft, n in faults if t0 <= ft <= t1})
    n_faults = sum(1 for ft, _n in faults if t0 <= ft <= t1)
    lost = sum(s for mt, s in missing if t0 <= mt <= t1)
    summary = PassSummary(
        number=number,
        t_start_ns=t0,
        t_end_ns=t1,
        duration_s=duration,
        distance_m=distance,
        area_ha=area,
        speed_mean_m_s=_div(distance, duration),
        start_lat_deg=s_lat,
        start_lon_deg=s_lon,
        start_alt_m=s_alt,
        end_lat_deg=e_lat,
        end_lon_deg=e_lon,
        end_alt_m=e_alt,
        gnss_fixes=int(gi.shape[0]),
        **stats,
        depth_mm_mean=depth_mean,
        slip_front_mean=_nanmean(c["slip_front"]),
        slip_rear_mean=_nanmean(c["slip_rear"]),
        fuel_l=fuel,
        fuel_l_ha=_div(fuel, area),
        drawbar_energy_kwh=energy,
        drawbar_kwh_l=_div(energy, fuel),
        dbp_kw_mean=_nanmean(c["dbp_kw"]),
        pde_mean=_nanmean(c["pde"]),
        work_rate_ha_h=_div(area, duration / 3600.0),
        specific_draught_kn_m=fx_mean / p.width_m,
        soil_resistance_kn=_resistance(c["fx_kn"], depth, c["set_depth_mm"], p),
        work_mode=mode,
        set_depth_mm=set_depth,
        in_band_share=_div(float(np.sum(dist_each[inside])), distance),
        faults=n_faults,
        fault_names=",".join(fault_list),
        samples_missing=int(lost),
        samples=int(t.size),
        ended_by=ended_by,
        cell_m=p.cell_m,
    )
    return summary, _cells(t, c, dt, dist_each, gnss, axle, p, set_depth)


def _cells(
    t: np.ndarray,
    c: dict[str, np.ndarray],
    dt: np.ndarray,
    dist_each: np.ndarray,
    gnss: np.ndarray,
    axle: Axle,
    p: PassParams,
    set_depth: float,
) -> list[Cell]:
    """Cut the pass every ``cell_m`` of travel: a sample belongs to the cell
    its interval starts in."""
    before = np.cumsum(dist_each) - dist_each  # distance at the start of each sample's interval
    idx = np.floor(before / p.cell_m).astype(np.int64)
    cells: list[Cell] = []
    bounds = np.flatnonzero(np.diff(idx)) + 1
    starts = np.concatenate(([0], bounds))
    ends = np.concatenate((bounds, [t.size]))
    for s, e in zip(starts.tolist(), ends.tolist(), strict=True):
        sl = slice(s, e)
        length = float(np.sum(dist_each[sl]))
        if length <= 0.0:
            continue
        ta = int(t[s]) - int(dt[s] * 1e9)
        tb = int(t[e - 1])
        lat0, lon0, _a0 = _position(gnss, ta)
        lat1, lon1, _a1 = _position(gnss, tb)
        _la, _lo, alt = _position(gnss, 0.5 * (ta + tb))
        fx = _nanmean(c["fx_kn"][sl])
        depth = _nanmean(c["depth_mm"][sl])
        area_ha = length * p.width_m / 10_000.0
        cells.append(
            Cell(
                index=int(idx[s]),
                t_start_ns=ta,
                t_end_ns=tb,
                along_m=float(before[s]),
                length_m=length,
                lat0_deg=lat0,
                lon0_deg=lon0,
                lat1_deg=lat1,
                lon1_deg=lon1,
                alt_m=alt,
                draught_kn=fx,
                depth_mm=depth,
                depth_error_mm=depth - set_depth,
                specific_draught_kn_m=fx / p.width_m,
                soil_resistance_kn=_resistance(c["fx_kn"][sl], c["depth_mm"][sl], c["set_depth_mm"][sl], p),
                slip_front=_nanmean(c["slip_front"][sl]),
                slip_rear=_nanmean(c["slip_rear"][sl]),
                fuel_l_ha=_div(_integral(c["fuel_l_h"][sl], dt[sl]) / 3600.0, area_ha),
                pitch_deg=_nanmean(c["pitch_deg"][sl]),
                sinkage_mm=_nanmean(c["sinkage_mm"][sl]),
                roughness_mm=_roughness(axle, ta, tb),
                samples=e - s,
            )
        )
    return cells
