"""Pass summaries and map cells: the records a pass produces (its parameters,
summary, cells) and the computation of them from a pass's buffered derived
state, GNSS fixes and axle heights. Detection is :mod:`processing.passes.tracker`.

Integrals (distance, fuel, drawbar energy) take each derived value as the
mean over the interval since the previous one (that is what the controller
publishes), intervals longer than ``max_dt_s`` clipped to it. Standard
deviations are sample standard deviations (ddof = 1), as the study tabulated.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass, fields

import numpy as np

from processing._num import Num
from processing.control import band_mm
from processing.geo import to_local, to_wgs84
from processing.maps.cells import ConfidenceRules
from processing.maps.cleaning import steady_state
from processing.maps.depth import Compliance, cell_source, fit_compliance, index_depth
from processing.maps.lever import tine_position
from processing.track import to_wkt, track

#: derived-state values the tracker keeps, in this order
DERIVED_FIELDS = (
    "fx_kn", "fy_kn", "dzf_kn", "dzr_kn", "pitch_deg", "sinkage_mm", "aid_mm", "iid_mm", "depth_mm",
    "slip_front", "slip_rear", "dbp_kw", "pde", "fuel_l_h", "speed_m_s", "depth_std_mm", "aid_faulted",
    "set_depth_mm",
)  # fmt: skip
#: ``depth_std_mm``: the tracking law's estimator's spread (NaN or 0 where the controller ran no estimator:
#: then ``depth_mm`` is not the estimator's); ``aid_faulted``: 1 where an AID fault was active, 0 where none
#: was, NaN where not known (the depth wheel then trusted where it reads)
#: the study's per-plot statistics: mean, max, min and standard deviation of each
STUDY_FIELDS = ("dzr_kn", "dzf_kn", "aid_mm", "iid_mm", "fx_kn", "fy_kn")
_COL = {n: i for i, n in enumerate(DERIVED_FIELDS)}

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
    #: a gap also ends after this long without travel (the tractor standing at the headland: lunch)
    gap_standstill_s: float = 30.0
    #: ground speed below which the tractor is standing, m/s
    standstill_m_s: float = 0.1
    #: a pass still in work after this long is ended (``max_duration``) and the next one starts there
    max_pass_s: float = 1800.0
    min_length_m: float = 20.0
    edge_rate_mm_s: float = 80.0
    edge_baseline_s: float = 0.1
    max_dt_s: float = 0.5
    #: steady state: between the first and last sample at this fraction of the pass's median depth
    steady_fraction: float = 0.85
    #: the antenna-to-tine lever arm: the tine this far behind and right of the GNSS antenna
    tine_behind_m: float = 2.8
    tine_right_m: float = 0.0
    #: the tine's compliance where the pass's own depth-wheel samples are too few to fit it
    #: (``[implement] tine_compliance_mm_kn``; :mod:`processing.maps.depth`)
    tine_compliance_mm_kn: float = 0.85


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
    ended_by: str  #: "raised" (headland or a stop), "max_duration" (split at PassParams.max_pass_s) or "recording_end"
    cell_m: float
    # the study's statistics over the steady state (the lowering and lifting edges left out, as the
    # study's plot statistics are): NaN in a summary made before they were
    dzr_kn_ss_mean: float = math.nan
    dzr_kn_ss_max: float = math.nan
    dzr_kn_ss_min: float = math.nan
    dzr_kn_ss_std: float = math.nan
    dzf_kn_ss_mean: float = math.nan
    dzf_kn_ss_max: float = math.nan
    dzf_kn_ss_min: float = math.nan
    dzf_kn_ss_std: float = math.nan
    aid_mm_ss_mean: float = math.nan
    aid_mm_ss_max: float = math.nan
    aid_mm_ss_min: float = math.nan
    aid_mm_ss_std: float = math.nan
    iid_mm_ss_mean: float = math.nan
    iid_mm_ss_max: float = math.nan
    iid_mm_ss_min: float = math.nan
    iid_mm_ss_std: float = math.nan
    fx_kn_ss_mean: float = math.nan
    fx_kn_ss_max: float = math.nan
    fx_kn_ss_min: float = math.nan
    fx_kn_ss_std: float = math.nan
    fy_kn_ss_mean: float = math.nan
    fy_kn_ss_max: float = math.nan
    fy_kn_ss_min: float = math.nan
    fy_kn_ss_std: float = math.nan
    steady_samples: int = 0
    steady_distance_m: float = math.nan
    #: the GNSS antenna's path from start to end, ``LINESTRING(lon lat, ...)`` simplified to 0.1 m
    #: (processing.track); "" without two positions
    track_wkt: str = ""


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
    # confidence (processing.maps.cells' rules): samples in the steady state with no fault raised
    # in the cell, the index's spread, where the depth came from, the GNSS fix, faults raised.
    # depth_source: "depth-wheel", "estimator" or "iid-compliance" (processing.maps.depth's rule) where
    # 90 % of the cell's samples at work share it, else "mixed"; "predicted" in cells made before (raw IID)
    kept_samples: int = 0
    resistance_sd_kn: float = math.nan
    depth_wheel_share: float = math.nan
    depth_source: str = ""
    fix_quality: int = 0
    rtk_share: float = math.nan
    faults_seen: int = 0
    confidence: str = ""
    heading_deg: float = math.nan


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
    """Sum of value x interval over the finite values; NaN when none is (not
    measured: a tractor without a fuel flowmeter has no fuel, not 0 L)."""
    m = np.isfinite(v)
    if not m.any():
        return math.nan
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


def index_depth_of(c: dict[str, np.ndarray], p: PassParams) -> tuple[np.ndarray, np.ndarray, Compliance]:
    """The depth the soil-resistance index divides by (mm), per sample its
    source (an index into :data:`processing.maps.depth.DEPTH_SOURCES`) and
    the compliance used, by the maps' rule (:mod:`processing.maps.depth`):
    the depth wheel where trusted, else the estimator's depth where the
    controller ran one, else IID less the tine's compliance (fitted on the
    pass's own trusted depth-wheel samples, else the configured one)."""
    aid, iid, fx = c["aid_mm"], c["iid_mm"], c["fx_kn"]
    wheel = np.isfinite(aid) & ~(c["aid_faulted"] == 1.0)
    sd = c["depth_std_mm"]
    est = np.where(np.isfinite(sd) & (sd > 0.0), c["depth_mm"], np.nan)
    comp = fit_compliance(iid, aid, fx, wheel, p.tine_compliance_mm_kn)
    depth, src = index_depth(iid, aid, wheel, fx, comp, est)
    return np.asarray(depth, dtype=np.float64), src, comp


def _resistance(fx: np.ndarray, depth: np.ndarray, set_depth: np.ndarray, p: PassParams) -> float:
    """Mean soil-resistance index over the samples at work depth (``depth``,
    the index's depth, at ``engage_fraction`` of the set depth or more); NaN
    when fewer than half the samples are."""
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
    steady = _steady(c, p)
    for n in STUDY_FIELDS:
        mean, mx, mn, sd = _nanstats(c[n][steady])
        stats.update({f"{n}_ss_mean": mean, f"{n}_ss_max": mx, f"{n}_ss_min": mn, f"{n}_ss_std": sd})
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
    idx_depth, idx_src, _comp = index_depth_of(c, p)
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
        soil_resistance_kn=_resistance(c["fx_kn"], idx_depth, c["set_depth_mm"], p),
        work_mode=mode,
        set_depth_mm=set_depth,
        in_band_share=_div(float(np.sum(dist_each[inside])), distance),
        faults=n_faults,
        fault_names=",".join(fault_list),
        samples_missing=int(lost),
        samples=int(t.size),
        ended_by=ended_by,
        cell_m=p.cell_m,
        steady_samples=int(steady.sum()),
        steady_distance_m=float(np.sum(dist_each[steady])),
        track_wkt=_track(gnss, gi, t0, t1, (s_lat, s_lon), (e_lat, e_lon)),
    )
    return summary, _cells(t, c, dt, dist_each, gnss, axle, p, set_depth, steady, faults, (idx_depth, idx_src))


def _track(gnss: np.ndarray, gi: np.ndarray, t0: int, t1: int, start: tuple[float, float],
           end: tuple[float, float]) -> str:  # fmt: skip
    """The pass's track: its start, the fixes within it, its end (the antenna's positions), simplified."""
    if not gnss.shape[0]:
        return ""
    inner = gi[(gi[:, 0] > t0) & (gi[:, 0] < t1)]
    lat = np.concatenate(([start[0]], inner[:, 1], [end[0]]))
    lon = np.concatenate(([start[1]], inner[:, 2], [end[1]]))
    return to_wkt(track(lat, lon))


def _steady(c: dict[str, np.ndarray], p: PassParams) -> np.ndarray:
    """The pass's samples between its lowering and lifting edges (on the depth the controller used)."""
    depth = c["depth_mm"] if np.isfinite(c["depth_mm"]).any() else c["iid_mm"]
    return steady_state(np.zeros(depth.size, dtype=np.int64), depth, p.steady_fraction)


def _at_tine(
    lat0: float, lon0: float, lat1: float, lon1: float, p: PassParams
) -> tuple[float, float, float, float, float]:
    """A cell's ends moved from the antenna to the tine by the lever arm, along the cell's own heading."""
    if not all(math.isfinite(v) for v in (lat0, lon0, lat1, lon1)):
        return lat0, lon0, lat1, lon1, math.nan
    e, n = to_local(np.array([lat0, lat1]), np.array([lon0, lon1]), lat0, lon0)
    de, dn = float(e[1] - e[0]), float(n[1] - n[0])
    if math.hypot(de, dn) < 0.05:  # standing still: no heading, the antenna's position stays
        return lat0, lon0, lat1, lon1, math.nan
    heading = math.degrees(math.atan2(de, dn)) % 360.0
    te, tn = tine_position(e, n, np.array([heading, heading]), p.tine_behind_m, p.tine_right_m)
    la, lo = to_wgs84(np.asarray(te), np.asarray(tn), lat0, lon0)
    return float(la[0]), float(lo[0]), float(la[1]), float(lo[1]), heading


def _fix(gnss: np.ndarray, ta: int, tb: int) -> tuple[int, float]:
    """The most common fix quality of the fixes in [ta, tb] (the nearest one if none) and the RTK-fixed share."""
    if gnss.shape[0] == 0 or gnss.shape[1] < 5:
        return 0, math.nan
    sel = (gnss[:, 0] >= ta) & (gnss[:, 0] <= tb)
    q = gnss[sel, 4] if sel.any() else gnss[[int(np.argmin(np.abs(gnss[:, 0] - 0.5 * (ta + tb))))], 4]
    vals, counts = np.unique(q.astype(np.int64), return_counts=True)
    return int(vals[int(np.argmax(counts))]), float(np.mean(q == 4))


def _cells(
    t: np.ndarray,
    c: dict[str, np.ndarray],
    dt: np.ndarray,
    dist_each: np.ndarray,
    gnss: np.ndarray,
    axle: Axle,
    p: PassParams,
    set_depth: float,
    steady: np.ndarray | None = None,
    faults: list[tuple[int, str]] | None = None,
    index: tuple[np.ndarray, np.ndarray] | None = None,
) -> list[Cell]:
    """Cut the pass every ``cell_m`` of travel: a sample belongs to the cell
    its interval starts in. A cell's ends are placed at the tine. ``index``:
    the index's depth and its sources (:func:`index_depth_of`; computed here
    without)."""
    rules = ConfidenceRules()
    idx_depth, idx_src = index if index is not None else index_depth_of(c, p)[:2]
    steady = np.ones(t.size, dtype=bool) if steady is None else steady
    fault_t = np.sort(np.asarray([ft for ft, _n in (faults or [])], dtype=np.int64))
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
        lat0, lon0, lat1, lon1, heading = _at_tine(lat0, lon0, lat1, lon1, p)
        fx = _nanmean(c["fx_kn"][sl])
        depth = _nanmean(c["depth_mm"][sl])
        area_ha = length * p.width_m / 10_000.0
        n_faults = int(np.searchsorted(fault_t, tb, "right") - np.searchsorted(fault_t, ta, "left"))
        kept = steady[sl] if n_faults == 0 else np.zeros(e - s, dtype=bool)
        d_idx = idx_depth[sl]
        at_work = kept & np.isfinite(c["fx_kn"][sl]) & (d_idx >= p.engage_fraction * set_depth)
        idx_v = np.asarray(soil_resistance_kn(c["fx_kn"][sl][at_work], d_idx[at_work], p.reference_depth_mm))
        idx_v = idx_v[np.isfinite(idx_v)]
        r_sd = float(np.std(idx_v, ddof=1)) if idx_v.size > 1 else math.nan
        r_mean = float(np.mean(idx_v)) if idx_v.size else math.nan
        wheel = float(np.mean(idx_src[sl] == 0))  # the trusted depth wheel's share
        quality, rtk = _fix(gnss, ta, tb)
        cv = r_sd / r_mean if r_mean > 0 else math.nan
        n_kept = int(idx_v.size)
        if (n_kept >= rules.high_kept and n_kept >= rules.high_kept_share * (e - s) and n_faults == 0
                and rtk >= rules.high_rtk_share
                and wheel >= rules.high_wheel_share and cv <= rules.high_cv):  # fmt: skip
            confidence = "high"
        elif n_kept < rules.low_kept or not rtk >= rules.low_rtk_share or not cv <= rules.low_cv:
            confidence = "low"
        else:
            confidence = "medium"
        source = cell_source(idx_src[sl][at_work] if at_work.any() else idx_src[sl])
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
                soil_resistance_kn=_resistance(c["fx_kn"][sl], d_idx, c["set_depth_mm"][sl], p),
                slip_front=_nanmean(c["slip_front"][sl]),
                slip_rear=_nanmean(c["slip_rear"][sl]),
                fuel_l_ha=_div(_integral(c["fuel_l_h"][sl], dt[sl]) / 3600.0, area_ha),
                pitch_deg=_nanmean(c["pitch_deg"][sl]),
                sinkage_mm=_nanmean(c["sinkage_mm"][sl]),
                roughness_mm=_roughness(axle, ta, tb),
                samples=e - s,
                kept_samples=n_kept,
                resistance_sd_kn=r_sd,
                depth_wheel_share=wheel,
                depth_source=source,
                fix_quality=quality,
                rtk_share=rtk,
                faults_seen=n_faults,
                confidence=confidence,
                heading_deg=heading,
            )
        )
    return cells
