"""The same simulated field under the tractor's own hitch control and under
tlog in each work mode: depth, draught, energy and fuel side by side.

The tractor's controls are set as an operator would set them: the dial is
searched (secant steps on whole-field runs) until the mean depth over the
field equals the set depth within ``DIAL_TOLERANCE_MM``."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from processing.closedloop import fast_config, run
from processing.config import Config
from processing.kinematics import alpha_for_depth_deg
from processing.simulator import DT_S, HitchMode, SimSpec, Truth, with_hitch

DIAL_TOLERANCE_MM = 5.0
#: depth and draught are judged this far into each pass, past the lowering
SKIP_M = 15.0
BAND_MM = 20.0

METHOD = (
    "Figures are the simulator's true values, weighted by distance, over each pass from "
    f"{SKIP_M:g} m after the lowering point to the raise point (headlands excluded). Depth is the true "
    "tine depth below the surface. in_band_share is the share of that distance within "
    f"+-{BAND_MM:g} mm of the set depth. Drawbar energy is the sum of true draught x ground speed x time, "
    "divided by the worked area (distance x implement width); fuel per hectare likewise. The tractor's "
    "dial is searched until its mean depth over the field is the set depth within "
    f"{DIAL_TOLERANCE_MM:g} mm."
)


@dataclass
class RunStats:
    """Distance-weighted figures of one run."""

    hitch: str
    set_depth_mm: float
    dial: float = math.nan
    distance_m: float = 0.0
    depth_sum: float = 0.0
    depth_sq: float = 0.0
    in_band_m: float = 0.0
    fx_sum: float = 0.0
    fx_sq: float = 0.0
    energy_kj: float = 0.0
    fuel_l: float = 0.0
    depth_max_mm: float = -math.inf
    aid_sum: float = 0.0
    aid_sq: float = 0.0
    width_m: float = 3.3

    def add(self, tr: Truth) -> None:
        m = (tr.pass_index >= 0) & (tr.along_m >= SKIP_M) & tr.lowered_cmd
        if not m.any():
            return
        w = tr.speed_m_s[m] * DT_S
        d = tr.depth_mm[m]
        fx = tr.fx_kn[m]
        self.distance_m += float(w.sum())
        self.depth_sum += float((w * d).sum())
        self.depth_sq += float((w * d * d).sum())
        self.in_band_m += float(w[np.abs(d - self.set_depth_mm) <= BAND_MM].sum())
        self.fx_sum += float((w * fx).sum())
        self.fx_sq += float((w * fx * fx).sum())
        aid = tr.aid_mm[m]
        self.aid_sum += float((w * aid).sum())
        self.aid_sq += float((w * aid * aid).sum())
        self.energy_kj += float((fx * w).sum())
        self.fuel_l += float((tr.fuel_l_h[m] * DT_S / 3600.0).sum())
        # the deepest 100 ms mean: a single sample's tine chatter is not tillage depth
        k = d.size // 100
        deepest = float(d[: k * 100].reshape(k, 100).mean(axis=1).max()) if k else float(d.mean())
        self.depth_max_mm = max(self.depth_max_mm, deepest)

    @property
    def area_ha(self) -> float:
        return self.distance_m * self.width_m / 10_000.0

    def _mean_std(self, s: float, sq: float) -> tuple[float, float]:
        if self.distance_m <= 0:
            return math.nan, math.nan
        mean = s / self.distance_m
        return mean, math.sqrt(max(sq / self.distance_m - mean * mean, 0.0))

    def as_dict(self) -> dict[str, float | str]:
        dm, ds = self._mean_std(self.depth_sum, self.depth_sq)
        fm, fs = self._mean_std(self.fx_sum, self.fx_sq)
        am, as_ = self._mean_std(self.aid_sum, self.aid_sq)
        area = self.area_ha
        return {
            "hitch": self.hitch,
            "set_depth_mm": self.set_depth_mm,
            "depth_mean_mm": round(dm, 2),
            "depth_std_mm": round(ds, 2),
            "in_band_share": round(self.in_band_m / self.distance_m, 4) if self.distance_m else math.nan,
            "draught_mean_kn": round(fm, 3),
            "draught_std_kn": round(fs, 3),
            "drawbar_energy_kwh_per_ha": round(self.energy_kj / 3600.0 / area, 3) if area else math.nan,
            "fuel_l_per_ha": round(self.fuel_l / area, 3) if area else math.nan,
            "depth_max_mm": round(self.depth_max_mm, 1),
            "aid_mean_mm": round(am, 2),
            "aid_std_mm": round(as_, 2),
            "dial": round(self.dial, 4),
        }


def run_stats(config: Config, spec: SimSpec, hitch: str, set_depth_mm: float) -> RunStats:
    """One whole-field run, closed loop with tlog for ``tlog-*`` hitches."""
    cfg = fast_config(config)
    use_tlog = hitch.startswith("tlog-")
    if use_tlog:
        mode = {"tlog-work-rate": "work-rate", "tlog-fuel": "fuel", "tlog-depth": "depth"}[hitch]
        cfg = replace(cfg, control=replace(cfg.control, work_mode=mode, set_depth_mm=set_depth_mm, enabled=True))  # type: ignore[arg-type]
        spec = with_hitch(spec, "tlog", alpha_for_depth_deg(set_depth_mm, cfg.fit))
    st = RunStats(hitch, set_depth_mm, dial=spec.hitch.dial, width_m=cfg.implement.width_m)
    for step in run(cfg, spec, use_tlog, derived=False):
        st.add(step.truth)
    return st


def calibrate_dial(
    config: Config,
    spec: SimSpec,
    mode: HitchMode,
    set_depth_mm: float,
    progress: Callable[[str], None] | None = None,
    max_runs: int = 7,
) -> RunStats:
    """Search the tractor's dial until its mean depth is the set depth; the final run's figures."""
    if mode == "draught":
        # lower-link pins carry about 1.6 times the draught (the top link pushes back)
        x0 = 1.6 * spec.soil.draught_400_kn * (set_depth_mm / 400.0) ** 2
    else:
        x0 = alpha_for_depth_deg(set_depth_mm, config.fit) - 2.0  # the tractor pitches nose-up in work
    tried: list[tuple[float, float, RunStats]] = []
    x = x0
    for i in range(max_runs):
        st = run_stats(config, with_hitch(spec, mode, x), mode, set_depth_mm)
        mean = st.depth_sum / st.distance_m if st.distance_m else math.nan
        tried.append((x, mean, st))
        if progress:
            progress(f"{mode}: dial {x:.3f} -> mean depth {mean:.1f} mm (run {i + 1})")
        if abs(mean - set_depth_mm) <= DIAL_TOLERANCE_MM * 0.6:
            break
        if len(tried) == 1:
            if mode == "draught":
                x = x * (set_depth_mm / mean) ** 2
            else:
                x = x + (set_depth_mm - mean) / config.fit.iid_mm[1]
        else:
            (xa, ma, _), (xb, mb, _) = tried[-2], tried[-1]
            x = xb + (set_depth_mm - mb) * (xb - xa) / (mb - ma) if mb != ma else xb
    best = min(tried, key=lambda t: abs(t[1] - set_depth_mm))
    return best[2]


HITCHES: tuple[str, ...] = ("position", "draught", "mixed", "tlog-work-rate", "tlog-fuel", "tlog-depth")


def compare(
    config: Config,
    spec: SimSpec,
    set_depth_mm: float,
    hitches: tuple[str, ...] = HITCHES,
    progress: Callable[[str], None] | None = None,
) -> list[dict[str, float | str]]:
    """Every hitch control on the same field and seed."""
    out = []
    for h in hitches:
        if h in ("position", "draught", "mixed"):
            st = calibrate_dial(config, spec, h, set_depth_mm, progress)  # type: ignore[arg-type]
        else:
            st = run_stats(config, spec, h, set_depth_mm)
            if progress:
                progress(f"{h}: done")
        out.append(st.as_dict())
    return out
