"""Pass detection and summaries on synthetic derived-state series."""

from __future__ import annotations

import itertools
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from processing.passes import DERIVED_FIELDS, PassParams, PassResult, PassTracker, soil_resistance_kn

RATE_HZ = 50
DT_NS = 1_000_000_000 // RATE_HZ
V = 1.4  # m/s
RAISED, WORK = -180.0, 400.0
EDGE_MM_S = 200.0


def _profile(segments: list[tuple[str, float]]) -> tuple[np.ndarray, np.ndarray, list[tuple[float, float]]]:
    """Depth per sample for ('work'|'raised', metres) segments driven at V; the
    true (start, end) distance of each work segment (the lowering starts at the
    segment's start, the lift at its end)."""
    depth: list[float] = []
    truth = []
    s = 0.0
    d = RAISED
    step = V / RATE_HZ
    for kind, length in segments:
        n = round(length / step)
        target = WORK if kind == "work" else RAISED
        if kind == "work":
            truth.append((s, s + length))
        for _ in range(n):
            d += float(np.clip(target - d, -EDGE_MM_S / RATE_HZ, EDGE_MM_S / RATE_HZ))
            depth.append(d)
        s += n * step
    dd = np.asarray(depth)
    return dd, np.arange(dd.size) * step, truth


def _feed(depth: np.ndarray, params: PassParams | None = None, noise: float = 0.0, seed: int = 0) -> list[PassResult]:
    rng = np.random.default_rng(seed)
    tr = PassTracker(params or PassParams())
    out: list[PassResult] = []
    col = {n: i for i, n in enumerate(DERIVED_FIELDS)}
    for k, d in enumerate(depth + rng.normal(0, noise, depth.size) if noise else depth):
        v = [math.nan] * len(DERIVED_FIELDS)
        v[col["iid_mm"]] = v[col["depth_mm"]] = v[col["aid_mm"]] = float(d)
        v[col["speed_m_s"]] = V
        v[col["set_depth_mm"]] = WORK
        v[col["fx_kn"]] = 36.0 * max(d, 0.0) ** 2 / WORK**2
        v[col["fuel_l_h"]] = 20.0
        v[col["dbp_kw"]] = v[col["fx_kn"]] * V
        out += tr.derived(10**18 + k * DT_NS, tuple(v), "depth")
    return out + tr.finish()


def _along(r: PassResult) -> tuple[float, float]:
    """(start, end) distance of a detected pass, from the stream's own clock."""
    s = r.summary
    return (s.t_start_ns - 10**18) / 1e9 * V, (s.t_end_ns - 10**18) / 1e9 * V


def test_two_passes_with_a_headland_are_found_within_half_a_metre() -> None:
    depth, _s, truth = _profile([("raised", 10), ("work", 120), ("raised", 25), ("work", 80), ("raised", 20)])
    res = _feed(depth, noise=1.0)
    assert [r.summary.number for r in res] == [1, 2]
    for r, (a, b) in zip(res, truth, strict=True):
        sa, sb = _along(r)
        assert abs(sa - a) < 0.5 and abs(sb - b) < 0.5, (sa, sb, a, b)
        assert r.summary.ended_by == "raised"
        assert abs(r.summary.distance_m - (b - a)) < 1.0


def test_a_lift_over_an_obstacle_does_not_split_the_pass() -> None:
    depth, _s, _t = _profile([("raised", 10), ("work", 50), ("raised", 3), ("work", 50), ("raised", 25)])
    res = _feed(depth)
    assert len(res) == 1
    assert res[0].summary.distance_m > 100


def test_a_short_dip_into_work_is_not_a_pass() -> None:
    depth, _s, _t = _profile([("raised", 10), ("work", 8), ("raised", 30)])
    tr_res = _feed(depth)
    assert tr_res == []


def test_a_pass_still_in_work_at_the_end_is_closed_as_cut_short() -> None:
    depth, _s, _t = _profile([("raised", 10), ("work", 60)])
    res = _feed(depth)
    assert len(res) == 1 and res[0].summary.ended_by == "recording_end"


@settings(max_examples=25, deadline=None)
@given(gap_m=st.floats(1.0, 40.0), noise=st.floats(0.0, 3.0), seed=st.integers(0, 1000))
def test_gaps_merge_below_the_merge_distance_and_split_above(gap_m: float, noise: float, seed: int) -> None:
    p = PassParams()
    depth, _s, _t = _profile([("raised", 10), ("work", 40), ("raised", gap_m), ("work", 40), ("raised", 40)])
    res = _feed(depth, p, noise, seed)
    # the depth is below the release threshold for the gap plus the lift and the drop (about 3 m at 1.4 m/s)
    if gap_m + 4.0 < p.merge_gap_m:
        assert len(res) == 1
    elif gap_m > p.merge_gap_m:
        assert len(res) == 2
    assert all(r.summary.distance_m >= p.min_length_m for r in res)


def test_cells_cut_the_pass_every_cell_length() -> None:
    depth, _s, _t = _profile([("raised", 10), ("work", 101), ("raised", 25)])
    (r,) = _feed(depth, PassParams(cell_m=5.0))
    lengths = [c.length_m for c in r.cells]
    assert all(abs(x - 5.0) < 0.05 for x in lengths[:-1])
    assert abs(sum(lengths) - r.summary.distance_m) < 1e-6
    assert [c.index for c in r.cells] == list(range(len(r.cells)))
    # no GNSS in this stream: cells without a position
    assert all(math.isnan(c.lat0_deg) for c in r.cells)
    assert r.summary.gnss_fixes == 0


def test_square_law_soil_resistance_is_depth_independent_for_square_law_soil() -> None:
    for d in (200.0, 300.0, 400.0, 500.0):
        assert math.isclose(soil_resistance_kn(36.0 * (d / 400.0) ** 2, d, 400.0), 36.0)
    assert math.isnan(soil_resistance_kn(10.0, 20.0, 400.0))
    a = soil_resistance_kn(np.array([9.0, 36.0]), np.array([200.0, 400.0]), 400.0)
    assert np.allclose(a, [36.0, 36.0])


def test_study_reference_pass_square_law_excess() -> None:
    # DESIGN.md: 36.896 kN at 407.13 mm against 400 mm set: the 7.13 mm excess costs about 3.5 % of draught
    at_set = soil_resistance_kn(36.896, 407.13, 400.0)
    assert math.isclose(1 - at_set / 36.896, 0.035, abs_tol=0.001)


# --- on simulated fields (the closed loop in simulated time, no files) -------------------------

_NAMES = {"aid_mm": "aid_corr_mm", "iid_mm": "iid_pred_mm"}


@pytest.mark.parametrize(
    ("seed", "hitch"),
    [(11, "draught"), (23, "mixed")],
)
def test_simulated_fields_passes_found_within_2_m_whatever_the_hitch_control(seed: int, hitch: str) -> None:
    from fieldsim import FieldSpec, HitchSpec, SimSpec
    from processing.config import load_preset
    from processing.geo import to_local
    from trials.closedloop import fast_config, run

    cfg = load_preset("mf8480")
    f = FieldSpec(passes=3, length_m=70.0, obstacles=((2, 30.0, 4.0),))
    dial = 13.0 if hitch == "mixed" else 65.0  # mixed: a lower-link angle; draught: kN on the pins
    spec = SimSpec(seed=seed, field=f, hitch=HitchSpec(mode=hitch, dial=dial))  # type: ignore[arg-type]
    tr = PassTracker(PassParams(width_m=cfg.implement.width_m))
    res: list[PassResult] = []
    # the truth's own start and end of work: where the tine crossed half its working depth, going in and out
    depth: list[np.ndarray] = []
    along: list[np.ndarray] = []
    index: list[np.ndarray] = []
    for step in run(fast_config(cfg), spec, use_tlog=True):
        depth.append(step.truth.depth_mm)
        along.append(step.truth.along_m)
        index.append(step.truth.pass_index)
        for b in step.blocks:
            g = b.gnss
            if g is not None:
                tr.gnss(b.t0_ns, g.lat_deg, g.lon_deg, g.alt_m, g.fix_quality)
        for d in step.outputs.derived:
            vals = tuple(float(d.values.get(_NAMES.get(n, n), math.nan)) for n in DERIVED_FIELDS[:-1])
            res += tr.derived(d.t_ns, (*vals, d.set_depth_mm), d.work_mode)
    res += tr.finish()
    assert len(res) == f.passes
    d, a, k = np.concatenate(depth), np.concatenate(along), np.concatenate(index)
    for i, r in enumerate(res):
        s = r.summary
        m = k == i
        worked = m & (d > 0.5 * float(np.median(d[m & (a > 20.0)])))
        a0, a1 = float(a[np.argmax(worked)]), float(a[len(worked) - 1 - np.argmax(worked[::-1])])
        assert 0.5 < a0 < 5.0  # the tine reaches its depth a few metres after the lowering point
        x0, x1 = (a0, a1) if i % 2 == 0 else (f.length_m - a0, f.length_m - a1)
        sx, sy = to_local(s.start_lat_deg, s.start_lon_deg, f.origin_lat_deg, f.origin_lon_deg)
        ex, ey = to_local(s.end_lat_deg, s.end_lon_deg, f.origin_lat_deg, f.origin_lon_deg)
        y = i * f.spacing_m
        assert math.hypot(float(sx) - x0, float(sy) - y) < 2.0
        # the end is found up to 2.5 m past the tine's way out (measured 2.1 m on seed 11's draught control
        # since issue 24's rigid tine: the raise takes the tine out faster than the smoothed depth follows)
        assert math.hypot(float(ex) - x1, float(ey) - y) < 2.5


def test_every_statistic_the_study_tabulated_per_plot_is_a_summary_column(shared_dir: Path) -> None:
    import csv

    from processing.passes import SUMMARY_FIELDS

    with open(shared_dir / "reference" / "field_summary_appendix_c.csv", newline="") as fh:
        metrics = {r["metric"] for r in csv.DictReader(fh)}
    assert len(metrics) >= 20
    for m in metrics:
        stat, name, unit = m.split("_")
        assert f"{name.lower()}_{unit.lower()}_{stat}" in SUMMARY_FIELDS, m


# --- a stop, and bounded buffers ----------------------------------------------------------------


def _row(d: float, speed: float) -> tuple[float, ...]:
    col = {n: i for i, n in enumerate(DERIVED_FIELDS)}
    v = [math.nan] * len(DERIVED_FIELDS)
    v[col["iid_mm"]] = v[col["depth_mm"]] = v[col["aid_mm"]] = d
    v[col["speed_m_s"]] = speed
    v[col["set_depth_mm"]] = WORK
    v[col["fx_kn"]] = 36.0 * max(d, 0.0) ** 2 / WORK**2
    return tuple(v)


def _drive(tr: PassTracker, segments: list[tuple[str, float, float]], t_ns: int = 10**18) -> tuple[list, int]:
    """Feed ('work'|'raised', seconds, speed m/s) segments at 50 Hz with axle blocks at 100 Hz;
    returns (passes with the sample time each came back at, the end time), checking buffers as it goes."""
    out = []
    d = RAISED
    for kind, seconds, speed in segments:
        target = WORK if kind == "work" else RAISED
        for k in range(round(seconds * RATE_HZ)):
            d += float(np.clip(target - d, -EDGE_MM_S / RATE_HZ, EDGE_MM_S / RATE_HZ))
            t_ns += DT_NS
            if k % 2 == 0:
                tr.axle(t_ns, 1_000_000, [500.0] * 10, [600.0] * 10)
                tr.axle(t_ns + 10_000_000, 1_000_000, [500.0] * 10, [600.0] * 10)
            if k % 5 == 0:
                tr.gnss(t_ns, 52.0, -0.6, 95.0, 4)
            out += [(r, t_ns) for r in tr.derived(t_ns, _row(d, speed), "depth")]
            _BUFFERED.append(tr.buffered())
    return out, t_ns


_BUFFERED: list[dict[str, int]] = []


def test_a_stop_at_the_headland_ends_the_pass_after_the_standstill_time_and_buffers_stay_bounded() -> None:
    p = PassParams()
    tr = PassTracker(p)
    _BUFFERED.clear()
    # a 100 s pass, a lift, then ten minutes standing at the headland (lunch), then the next pass
    res, t_end = _drive(tr, [("raised", 5, V), ("work", 100, V), ("raised", 3, V), ("raised", 600, 0.0),
                             ("work", 60, V), ("raised", 20, V)])
    res += [(r, t_end) for r in tr.finish()]
    assert [r.summary.ended_by for r, _t in res] == ["raised", "raised"]
    first, came_at = res[0]
    # PASS_ENDED comes once the tractor has stood for gap_standstill_s, not after the break
    lift_t = 10**18 + int((5 + 100) * 1e9)
    assert came_at - lift_t <= (3 + p.gap_standstill_s + 1) * 1e9
    assert abs(first.summary.distance_m - 100 * V) < 2.0
    during_stop = _BUFFERED[round((5 + 100 + 3 + 60) * RATE_HZ) : round((5 + 100 + 3 + 600) * RATE_HZ)]
    assert max(b["derived"] for b in during_stop) <= 4096
    # axle samples: no more than the derived rows' span plus 10 s, at 1 kHz
    assert max(b["axle"] for b in during_stop) <= (4096 / RATE_HZ + 10 + 1) * 1000
    assert max(b["gnss"] for b in during_stop) <= (4096 / RATE_HZ + 10 + 1) * 10


def test_a_short_stop_in_a_gap_does_not_split_the_pass() -> None:
    tr = PassTracker(PassParams())
    res, _t_end = _drive(tr, [("raised", 5, V), ("work", 40, V), ("raised", 10, 0.0), ("work", 40, V),
                             ("raised", 30, V)])
    assert len(res) == 1 and res[0][0].summary.distance_m > 100


def test_a_pass_longer_than_the_limit_is_split_where_the_next_one_starts() -> None:
    p = PassParams(max_pass_s=60.0)
    tr = PassTracker(p)
    _BUFFERED.clear()
    res, _t_end = _drive(tr, [("raised", 5, V), ("work", 150, V), ("raised", 30, V)])
    passes = [r for r, _t in res]
    assert [r.summary.ended_by for r in passes] == ["max_duration", "max_duration", "raised"]
    assert [r.summary.number for r in passes] == [1, 2, 3]
    for a, b in itertools.pairwise(passes):
        assert 0 < b.summary.t_start_ns - a.summary.t_end_ns <= DT_NS  # back to back
    assert abs(sum(r.summary.distance_m for r in passes) - 150 * V) < 2.0
    # at most the rows kept before a pass (4096) and one pass's
    assert max(b["derived"] for b in _BUFFERED) <= 4096 + (p.max_pass_s + 2) * RATE_HZ
    assert [n for n, _t in tr.started] == [1, 2, 3]


def _feed_with_gnss(depth: np.ndarray, params: PassParams, quality: int = 4) -> list[PassResult]:
    """As _feed, with an RTK antenna driving due north at V from the origin, fixes at 10 Hz."""
    from processing.geo import to_wgs84

    tr = PassTracker(params)
    out: list[PassResult] = []
    col = {n: i for i, n in enumerate(DERIVED_FIELDS)}
    for k, d in enumerate(depth):
        t = 10**18 + k * DT_NS
        if k % 5 == 0:
            lat, lon = to_wgs84(np.array([0.0]), np.array([k * V / RATE_HZ]), 52.0, -0.6)
            tr.gnss(t, float(lat[0]), float(lon[0]), 95.0, quality)
        v = [math.nan] * len(DERIVED_FIELDS)
        v[col["iid_mm"]] = v[col["depth_mm"]] = v[col["aid_mm"]] = float(d)
        v[col["speed_m_s"]] = V
        v[col["set_depth_mm"]] = WORK
        v[col["fx_kn"]] = 36.0 * max(d, 0.0) ** 2 / WORK**2
        out += tr.derived(t, tuple(v), "depth")
    return out + tr.finish()


def test_steady_state_statistics_leave_out_the_lowering_and_lifting_edges() -> None:
    depth, _s, _t = _profile([("raised", 10), ("work", 60), ("raised", 25)])
    (r,) = _feed(depth)
    s = r.summary
    # the pass runs from implement lowered to raised: its minimum depth is the raised linkage's
    assert s.aid_mm_min < 0.0
    assert s.aid_mm_ss_min >= 0.85 * WORK and s.aid_mm_ss_max == pytest.approx(WORK)
    assert s.fx_kn_ss_mean == pytest.approx(36.0, rel=5e-3) and s.fx_kn_mean < s.fx_kn_ss_mean - 1.0
    assert 0 < s.steady_samples < s.samples
    assert 0 < s.steady_distance_m < s.distance_m


def test_cells_are_placed_at_the_tine() -> None:
    from processing.geo import to_local

    depth, _s, _t = _profile([("raised", 10), ("work", 60), ("raised", 25)])
    (at_tine,) = _feed_with_gnss(depth, PassParams(tine_behind_m=2.8, tine_right_m=0.5))
    (at_antenna,) = _feed_with_gnss(depth, PassParams(tine_behind_m=0.0))
    assert len(at_tine.cells) == len(at_antenna.cells) > 5
    for a, b in zip(at_tine.cells, at_antenna.cells, strict=True):
        ax, ay = to_local(np.array([a.lat0_deg, a.lat1_deg]), np.array([a.lon0_deg, a.lon1_deg]), 52.0, -0.6)
        bx, by = to_local(np.array([b.lat0_deg, b.lat1_deg]), np.array([b.lon0_deg, b.lon1_deg]), 52.0, -0.6)
        # driving north: the tine 2.8 m south of the antenna and 0.5 m east (to its right)
        assert np.allclose(ay, by - 2.8, atol=0.01) and np.allclose(ax, bx + 0.5, atol=0.01)
        assert a.heading_deg == pytest.approx(0.0, abs=0.1)
    # the pass's own start and end stay the antenna's (where the tractor was)
    assert at_tine.summary.start_lat_deg == at_antenna.summary.start_lat_deg


def test_cells_carry_their_confidence() -> None:
    depth, _s, _t = _profile([("raised", 10), ("work", 60), ("raised", 25)])
    (r,) = _feed_with_gnss(depth, PassParams())
    mid = r.cells[len(r.cells) // 2]
    assert mid.kept_samples == mid.samples and mid.faults_seen == 0
    assert mid.fix_quality == 4 and mid.rtk_share == 1.0
    assert mid.depth_source == "depth-wheel" and mid.depth_wheel_share == 1.0
    assert mid.resistance_sd_kn == pytest.approx(0.0, abs=1e-9) and mid.confidence == "high"
    first = r.cells[0]  # the lowering: out of the steady state
    assert first.kept_samples < first.samples and first.confidence != "high"
    (float_fix,) = _feed_with_gnss(depth, PassParams(), quality=5)
    assert float_fix.cells[len(r.cells) // 2].rtk_share == 0.0
    assert float_fix.cells[len(r.cells) // 2].confidence == "low"


def _feed_index(depth: np.ndarray, how: str, compliance_mm_kn: float = 0.85) -> PassResult:
    """A pass on square-law soil (36 kN at 400 mm) whose true depth is ``depth``,
    as the controller recorded it ``how``: "study" (no depth wheel, its depth
    the predicted IID, which reads the tine ``compliance_mm_kn`` x draught deep),
    "estimator" (the tracking law: its depth the estimator's, IID as in
    "study"), "faulted-wheel" (a depth wheel reading 60 mm shallow under an
    AID fault, the depth the study law's IID)."""
    tr = PassTracker(PassParams())
    out: list[PassResult] = []
    col = {n: i for i, n in enumerate(DERIVED_FIELDS)}
    for k, d in enumerate(depth):
        v = [math.nan] * len(DERIVED_FIELDS)
        fx = 36.0 * max(d, 0.0) ** 2 / WORK**2
        iid = float(d) + compliance_mm_kn * fx
        v[col["iid_mm"]] = v[col["depth_mm"]] = iid
        v[col["aid_faulted"]] = 0.0
        if how == "estimator":
            v[col["depth_mm"]], v[col["depth_std_mm"]] = float(d), 8.0
        elif how == "old-recording":  # a DerivedState from before the estimator reads its spread as 0
            v[col["depth_std_mm"]] = 0.0
        elif how == "faulted-wheel":
            v[col["aid_mm"]], v[col["aid_faulted"]] = float(d) - 60.0, 1.0
        v[col["speed_m_s"]] = V
        v[col["set_depth_mm"]] = WORK
        v[col["fx_kn"]] = fx
        out += tr.derived(10**18 + k * DT_NS, tuple(v), "depth")
    (r,) = out + tr.finish()
    return r


@pytest.mark.parametrize(("how", "source"), [("study", "iid-compliance"), ("estimator", "estimator"),
                                             ("faulted-wheel", "iid-compliance"),
                                             ("old-recording", "iid-compliance")])  # fmt: skip
def test_the_summary_index_never_divides_by_raw_iid(how: str, source: str) -> None:
    # raw IID reads 30.6 mm deep at 36 kN: the old index, 36 x (400/430.6)^2 = 31.1 kN, 14 % low
    depth, _s, _t = _profile([("raised", 10), ("work", 60), ("raised", 25)])
    r = _feed_index(depth, how)
    mid = r.cells[2 : len(r.cells) - 2]
    assert mid and all(c.depth_source == source for c in mid), [c.depth_source for c in r.cells]
    assert all(c.soil_resistance_kn == pytest.approx(36.0, rel=2e-3) for c in mid)
    assert r.summary.soil_resistance_kn == pytest.approx(36.0, rel=2e-3)
    assert all(c.depth_wheel_share == 0.0 for c in mid)
    # the cell's depth stays the controller's (its error to the set depth is the controller's)
    assert mid[0].depth_mm == pytest.approx(WORK + (0.85 * 36.0 if how != "estimator" else 0.0), abs=0.5)


def test_the_summary_compliance_is_fitted_on_the_pass_s_own_depth_wheel() -> None:
    # a wheel for the first half of the work; the tine's compliance 2.0 mm/kN, not the configured 0.85
    from processing.passes.summary import index_depth_of

    rng = np.random.default_rng(3)
    n = 2000
    d = 400.0 + rng.normal(0.0, 30.0, n)
    fx = 36.0 * (d / WORK) ** 2 * rng.uniform(0.7, 1.3, n)
    c = {k: np.full(n, np.nan) for k in DERIVED_FIELDS}
    c["fx_kn"], c["iid_mm"], c["aid_faulted"] = fx, d + 2.0 * fx, np.zeros(n)
    c["depth_mm"] = c["iid_mm"]
    c["aid_mm"] = np.where(np.arange(n) < n // 2, d, np.nan)
    depth, src, comp = index_depth_of(c, PassParams())
    assert comp.source == "fitted" and comp.mm_per_kn == pytest.approx(2.0, abs=1e-6)
    assert set(src[: n // 2].tolist()) == {0} and set(src[n // 2 :].tolist()) == {1}
    assert np.allclose(depth, d, atol=1e-6)
