"""tlog's slip against the simulator's own: the simulated chains through
tlog's calibrators (edge-timed wheel speeds) and model chain, the driven
wheels' rolling radii calibrated on the headlands by the live tracker
(:class:`processing.rolling.RadiusTracker`, the controller's) and applied
from the block it changes on, each pass's mean slip and the displayed slip
compared with the truth."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from fieldsim import SimSpec
from fieldsim.rig import SimRig
from processing.blocks import ChainCalibrator
from processing.chain import Channels, Derived, ModelParams, evaluate
from processing.config import Config
from processing.rolling import RadiusState, RadiusTracker, start_rel_std

_NAMES = ("LLP", "RLP", "FTL", "LLR", "RLR", "ELP", "FAH", "RAH", "AID", "FOS", "FNS", "ROS", "RNS", "SOG")


@dataclass
class SlipRun:
    """Per pass (rear slip, fractions, over its steady work: in work, the
    pass's first 6 m, the M/T window's lag, left out): tlog's mean and the
    truth's (by distance), the radius used (mm); and there the displayed
    (M/T window) slip's errors against the truth's slip over the same window."""

    pass_tlog: list[float] = field(default_factory=list)
    pass_truth: list[float] = field(default_factory=list)
    pass_radius_mm: list[float] = field(default_factory=list)
    display_err: list[np.ndarray] = field(default_factory=list)
    radius_after_mm: list[float] = field(default_factory=list)  #: the estimate after each headland
    #: the last state the tracker gave (None: the radius never changed): what the next session is stored from
    final: RadiusState | None = None
    source: str = ""

    def display_rms(self) -> float:
        e = np.concatenate(self.display_err) if self.display_err else np.zeros(0)
        return float(np.sqrt(np.mean(e * e))) if e.size else float("nan")


def with_rear_radius(config: Config, radius_mm: float) -> Config:
    """The configuration with another configured rear rolling radius."""
    return dataclasses.replace(config, tractor=dataclasses.replace(config.tractor, rear_static_radius_mm=radius_mm))


def stored_from(config: Config, state: RadiusState) -> Config:
    """The configuration a session starts from after ``state`` was stored (``tlog record``'s
    :func:`logger.agronomy.feed.start_radius`: the radii and their error, with the drift since)."""
    t = dataclasses.replace(config.tractor, rear_static_radius_mm=state.rear_mm, front_static_radius_mm=state.front_mm,
                            rolling_radius_rel_std=start_rel_std(state.rel_std))  # fmt: skip
    return dataclasses.replace(config, tractor=t)


def run_slip(config: Config, spec: SimSpec, calibrate: bool = True, chunk: int = 1000) -> SlipRun:
    """One simulated field (the tractor's own hitch) through tlog's slip."""
    rig = SimRig(config, spec, chunk=chunk)
    cals = {c: ChainCalibrator(config, c) for c in ("pins", "links", "pots", "encoders")}
    params = ModelParams.from_config(config)
    t = config.tractor
    tracker = RadiusTracker(config)
    out = SlipRun()
    win_n = round(config.chains["encoders"].window_ms)  # 1 kHz samples in the M/T window
    hist_v = np.zeros(0)
    hist_vt = np.zeros(0)
    cur_pass = -1
    cur: dict[str, list[np.ndarray]] = {"s": [], "vr": [], "v": []}
    radius, radius_f = t.rear_static_radius_mm, t.front_static_radius_mm
    need_radius = False

    def close_pass() -> None:
        if cur_pass >= 0 and cur["s"]:
            s = np.concatenate(cur["s"])
            v, vr = np.concatenate(cur["v"]), np.concatenate(cur["vr"])
            out.pass_tlog.append(float(np.nanmean(s)))
            out.pass_truth.append(float(1.0 - v.sum() / vr.sum()))
        cur["s"], cur["v"], cur["vr"] = [], [], []


    while not rig.finished:
        tr, raws = rig.advance()
        by: dict[str, list[np.ndarray]] = {}
        t0: dict[str, int] = {}
        before = (radius, radius_f)
        radius_at: list[tuple[int, float, float]] = []  #: (encoder sample from which on, rear, front)
        for r in raws:
            if r.chain in cals:
                b = cals[r.chain].calibrate(r.t0_ns, r.counts, r.supply_v, r.excitation_v)
                t0.setdefault(r.chain, r.t0_ns)
                for name, data in b.channels.items():
                    by.setdefault(name, []).append(data.value)
                st = tracker.take(b) if calibrate else None
                if st is not None:
                    radius_at.append((sum(a.size for a in by["ROS"]), st.rear_mm, st.front_mm))
                    out.radius_after_mm.append(st.rear_mm)
                    out.final = st
                    out.source = st.ground_speed
                    radius, radius_f = st.rear_mm, st.front_mm
        if not all(ch in by for ch in _NAMES) or len({len(np.concatenate(by[c])) for c in _NAMES}) != 1:
            continue
        v = {c: np.concatenate(by[c]) for c in _NAMES}
        n = v["ELP"].size
        tt = t0["pots"] + np.arange(n, dtype=np.int64) * 1_000_000
        ti = np.clip(np.searchsorted(tr.t_ns, tt), 0, tr.t_ns.size - 1)
        ch = Channels(
            llp_kn=v["LLP"], rlp_kn=v["RLP"], ftl_kn=v["FTL"], llr_kn=v["LLR"], rlr_kn=v["RLR"], alpha_deg=v["ELP"],
            fah_mm=v["FAH"], rah_mm=v["RAH"], aid_mm=v["AID"], fos_rad_s=v["FOS"], fns_rad_s=v["FNS"],
            ros_rad_s=v["ROS"], rns_rad_s=v["RNS"], sog_m_s=v["SOG"], fuel_l_h=np.zeros(n),
        )  # fmt: skip
        # the radii in use at each sample: as the controller applies them, from the block that changed them
        d = _evaluate_pieces(ch, params, before, radius_at, n)
        # the truth at these samples: the pass, slip over the M/T window by distance
        vg, sr = tr.speed_m_s[ti], tr.slip_rear[ti]
        vt = vg / (1.0 - sr)
        hist_v, hist_vt = np.concatenate((hist_v, vg))[-(win_n + n) :], np.concatenate((hist_vt, vt))[-(win_n + n) :]
        cv, cvt = np.concatenate(([0.0], np.cumsum(hist_v))), np.concatenate(([0.0], np.cumsum(hist_vt)))
        hi = np.arange(hist_v.size - n, hist_v.size) + 1
        lo = np.maximum(hi - win_n, 0)
        true_win = 1.0 - (cv[hi] - cv[lo]) / (cvt[hi] - cvt[lo])
        pidx = tr.pass_index[ti]
        work = (pidx >= 0) & (tr.depth_mm[ti] > 100.0)
        p = int(pidx.max()) if (pidx >= 0).any() else -1
        if p >= 0 and p != cur_pass:
            close_pass()
            cur_pass = p
            need_radius = True
        # in work with the whole M/T window in work (the pass's first metres are the window's lag)
        steady = work & (tr.along_m[ti] > 6.0)
        if steady.any() and need_radius:
            # the rear radius in use at the pass's first sample of steady work (the first its mean takes)
            k0 = int(np.flatnonzero(steady)[0])
            out.pass_radius_mm.append(next((r for k, r, _f in reversed(radius_at) if k <= k0), before[0]))
            need_radius = False
        if steady.any():
            cur["s"].append(d.slip_rear[steady])
            cur["v"].append(vg[steady])
            cur["vr"].append(vt[steady])
            out.display_err.append((d.slip_rear - true_win)[steady])
    close_pass()
    return out


def _evaluate_pieces(
    ch: Channels[Any], params: ModelParams, start: tuple[float, float],
    changes: list[tuple[int, float, float]], n: int,
) -> Derived[Any]:
    """The models over the samples, each stretch with the radii in use in it (rear, front mm)."""
    bounds = [(0, *start)] + [(min(k, n), r, f) for k, r, f in changes]
    parts = []
    for i, (lo, r, f) in enumerate(bounds):
        hi = bounds[i + 1][0] if i + 1 < len(bounds) else n
        if hi > lo:
            sub = Channels(**{k: getattr(ch, k)[lo:hi] for k in ch.__dataclass_fields__})
            parts.append(evaluate(sub, dataclasses.replace(params, r_rear=r, r_front=f)))
    if len(parts) == 1:
        return parts[0]
    return Derived(*(np.concatenate([getattr(p, k) for p in parts]) for k in parts[0].__dataclass_fields__))
