"""Map cells at the tine, with the confidence an agronomist needs.

A cell is ``cell_m`` of the tine's travel in one pass (the last one of a
pass may be shorter): its samples are the pass's samples whose tine
position falls in that stretch. Each cell carries the soil-resistance index
of its kept samples (mean, spread, standard error), the depth, draught and
speed, and its confidence:

- ``samples`` (in the pass there) and ``kept`` (after cleaning);
- ``resistance_sd_kn``, the spread within the cell, and its coefficient of variation;
- ``depth_wheel_share`` and ``depth_source``: "depth-wheel" (>= 90 % of the
  kept samples measured by the depth wheel), "predicted" (<= 10 %, the
  linkage's IID stood in) or "mixed";
- ``fix_quality`` (the cell's most common GGA quality), ``fix_quality_min``
  and ``rtk_share`` (share of its samples with RTK fixed);
- ``faults_seen``: samples of the cell with any fault active;
- ``confidence``: "high", "medium" or "low" by :class:`ConfidenceRules`
  (also used for the database's cells, :mod:`processing.passes.summary`).

Elevation and roughness are the tractor's, not the tine's: each cell also
holds the mean ground point and ground elevation of its RTK-fixed samples
(``ground_e_m``, ``ground_n_m``, ``elevation_m``) and the axle heights'
roughness over it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from processing._num import FloatArray
from processing.maps.undulation import roughness_by_group

FIX_NAMES = {0: "none", 1: "gnss", 2: "dgnss", 3: "pps", 4: "rtk-fixed", 5: "rtk-float", 6: "estimated"}


@dataclass(frozen=True)
class ConfidenceRules:
    """How a cell's confidence label is given."""

    high_kept: int = 20
    high_kept_share: float = 0.5  #: of the cell's samples
    high_rtk_share: float = 0.95
    high_wheel_share: float = 0.9
    high_cv: float = 0.25
    low_kept: int = 5
    low_rtk_share: float = 0.5
    low_cv: float = 0.5

    def describe(self) -> str:
        return (
            f"high: >= {self.high_kept} kept samples and >= {self.high_kept_share:g} of the cell's, no fault, "
            f"RTK share >= {self.high_rtk_share:g}, depth wheel "
            f"share >= {self.high_wheel_share:g}, CV <= {self.high_cv:g}; low: < {self.low_kept} kept samples, "
            f"RTK share < {self.low_rtk_share:g} or CV > {self.low_cv:g}; medium otherwise"
        )


@dataclass
class CellInputs:
    """Per-sample arrays the cells are built from (time order; ``code`` 0 = kept)."""

    t_s: FloatArray
    pass_id: np.ndarray
    tine_e_m: FloatArray
    tine_n_m: FloatArray
    heading_deg: FloatArray
    code: np.ndarray
    index_kn: FloatArray
    draught_kn: FloatArray
    depth_mm: FloatArray
    speed_m_s: FloatArray
    depth_from_wheel: np.ndarray
    fix_quality: np.ndarray
    faulted: np.ndarray
    ground_e_m: FloatArray
    ground_n_m: FloatArray
    ground_z_m: FloatArray
    fah_mm: FloatArray
    rah_mm: FloatArray


def segments(pass_id: np.ndarray, e: FloatArray, n: FloatArray, cell_m: float) -> np.ndarray:
    """Cell label of each sample (-1 outside passes), in time order: consecutive integers."""
    pid = np.asarray(pass_id)
    label = np.full(pid.size, -1, dtype=np.int64)
    inp = np.flatnonzero(pid >= 0)
    if not inp.size:
        return label
    pe, pn, pp = e[inp], n[inp], pid[inp]
    step = np.zeros(inp.size)
    step[1:] = np.hypot(np.diff(pe), np.diff(pn))
    new_run = np.ones(inp.size, dtype=bool)
    new_run[1:] = (pp[1:] != pp[:-1]) | (inp[1:] != inp[:-1] + 1)
    step[new_run | ~np.isfinite(step)] = 0.0
    along = np.cumsum(step)
    run = np.cumsum(new_run) - 1
    run_start = along[np.flatnonzero(new_run)]
    cell = np.floor((along - run_start[run]) / cell_m).astype(np.int64)
    key = run * (1 << 32) + cell
    change = np.ones(inp.size, dtype=bool)
    change[1:] = key[1:] != key[:-1]
    label[inp] = np.cumsum(change) - 1
    return label


def make_cells(
    s: CellInputs,
    cell_m: float,
    width_m: float,
    tines: int,
    reference_depth_mm: float,
    rules: ConfidenceRules = ConfidenceRules(),
) -> dict[str, np.ndarray]:
    """The cells as columns (numpy arrays, one row per cell)."""
    label = segments(s.pass_id, s.tine_e_m, s.tine_n_m, cell_m)
    inside = label >= 0
    g = label[inside]
    ncell = int(g.max()) + 1 if g.size else 0

    def col(a: np.ndarray) -> np.ndarray:
        return np.asarray(a)[inside]

    kept = col(s.code) == 0
    cnt = np.bincount(g, minlength=ncell).astype(np.float64)

    def mean_of(v: np.ndarray, m: np.ndarray) -> tuple[FloatArray, FloatArray]:
        vv = np.asarray(v, dtype=np.float64)
        mm = m & np.isfinite(vv)
        c = np.asarray(np.bincount(g, mm.astype(np.float64), ncell), dtype=np.float64)
        sm = np.bincount(g, np.where(mm, vv, 0.0), ncell)
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.asarray(np.where(c > 0, sm / c, np.nan), dtype=np.float64), c

    def sd_of(v: np.ndarray, m: np.ndarray, mu: FloatArray, c: FloatArray) -> FloatArray:
        vv = np.asarray(v, dtype=np.float64)
        mm = m & np.isfinite(vv)
        ss = np.bincount(g, np.where(mm, (vv - mu[g]) ** 2, 0.0), ncell)
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(c > 1, np.sqrt(ss / (c - 1)), np.nan)

    allm = np.ones(g.size, dtype=bool)
    res, nk = mean_of(col(s.index_kn), kept)
    res_sd = sd_of(col(s.index_kn), kept, res, nk)
    depth, nd = mean_of(col(s.depth_mm), kept)
    depth_sd = sd_of(col(s.depth_mm), kept, depth, nd)
    draught, _ = mean_of(col(s.draught_kn), kept)
    speed, _ = mean_of(col(s.speed_m_s), kept)
    wheel, _ = mean_of(col(s.depth_from_wheel).astype(np.float64), kept)
    te, _ = mean_of(col(s.tine_e_m), allm)
    tn, _ = mean_of(col(s.tine_n_m), allm)
    q = col(s.fix_quality).astype(np.int64)
    rtk, _ = mean_of((q == 4).astype(np.float64), allm)
    qmin = np.full(ncell, 99, dtype=np.int64)
    np.minimum.at(qmin, g, q)
    qmode = np.argmax(np.stack([np.bincount(g, (q == k).astype(np.float64), ncell) for k in range(9)]), axis=0)
    faults = np.bincount(g, col(s.faulted).astype(np.float64), ncell).astype(np.int64)
    rtk_fixed = q == 4
    ge, _ = mean_of(col(s.ground_e_m), rtk_fixed)
    gn, _ = mean_of(col(s.ground_n_m), rtk_fixed)
    gz, _ = mean_of(col(s.ground_z_m), rtk_fixed)
    rough = roughness_by_group(g, col(s.t_s), col(s.fah_mm), col(s.rah_mm))
    if rough.size < ncell:
        rough = np.concatenate((rough, np.full(ncell - rough.size, np.nan)))
    # ends of each cell (first and last sample), the pass and the index within it
    first = np.flatnonzero(np.r_[True, g[1:] != g[:-1]])
    last = np.r_[first[1:] - 1, g.size - 1]
    e_all, n_all = col(s.tine_e_m), col(s.tine_n_m)
    pid = col(s.pass_id)[first].astype(np.int64)
    new_pass = np.r_[True, pid[1:] != pid[:-1]]
    idx_in_pass = np.arange(ncell) - np.maximum.accumulate(np.where(new_pass, np.arange(ncell), 0))
    length = np.hypot(e_all[last] - e_all[first], n_all[last] - n_all[first])
    with np.errstate(invalid="ignore", divide="ignore"):
        cv = np.where(res > 0, res_sd / res, np.nan)
        se = np.where(nk > 0, res_sd / np.sqrt(nk), np.nan)
    nk_i = nk.astype(np.int64)
    high = (
        (nk_i >= rules.high_kept) & (nk >= rules.high_kept_share * cnt) & (faults == 0) & (rtk >= rules.high_rtk_share)
        & (wheel >= rules.high_wheel_share) & (cv <= rules.high_cv)
    )  # fmt: skip
    low = (nk_i < rules.low_kept) | (rtk < rules.low_rtk_share) | ~(cv <= rules.low_cv)
    confidence = np.where(high, "high", np.where(low, "low", "medium"))
    source = np.where(wheel >= 0.9, "depth-wheel", np.where(wheel <= 0.1, "predicted", "mixed"))
    source = np.where(np.isfinite(wheel), source, "none")
    t_all = col(s.t_s)
    return {
        "pass_id": pid,
        "cell_index": idx_in_pass.astype(np.int64),
        "t_start_s": t_all[first],
        "t_end_s": t_all[last],
        "e_m": te,
        "n_m": tn,
        "e0_m": e_all[first],
        "n0_m": n_all[first],
        "e1_m": e_all[last],
        "n1_m": n_all[last],
        "length_m": length,
        "samples": cnt.astype(np.int64),
        "kept": nk_i,
        "resistance_kn": res,
        "resistance_sd_kn": res_sd,
        "resistance_se_kn": se,
        "resistance_cv": cv,
        "resistance_kn_m": res / width_m,
        "resistance_per_tine_kn": res / tines,
        "resistance_kpa": res / (width_m * reference_depth_mm / 1000.0),
        "draught_kn": draught,
        "depth_mm": depth,
        "depth_sd_mm": depth_sd,
        "speed_m_s": speed,
        "depth_wheel_share": wheel,
        "depth_source": source,
        "fix_quality": qmode.astype(np.int64),
        "fix_quality_min": qmin,
        "fix": np.asarray([FIX_NAMES.get(int(k), str(int(k))) for k in qmode], dtype=object).astype(str),
        "rtk_share": rtk,
        "faults_seen": faults,
        "confidence": confidence,
        "ground_e_m": ge,
        "ground_n_m": gn,
        "elevation_m": gz,
        "roughness_mm": rough[:ncell],
    }
