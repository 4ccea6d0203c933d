"""The physics that bounds a depth controller on the simulated field: the
share of the tractor's own position control's true-depth variance below a
loop bandwidth, and what a perfect controller with that bandwidth would
reach (all the variance below it removed, none above it touched).

    python scripts/depth_spectrum.py --seeds 1,2,3,4,5 [--json]

Position control with its dial set as ``tlog sim compare --dial once`` sets
it; the true depth in work (headlands and each pass's first 15 m left out),
each pass's own mean removed, its spectrum by Welch (scipy), per seed."""

from __future__ import annotations

import argparse
import json
import math

import numpy as np
from scipy.signal import welch

from fieldsim import FieldSpec, SimSpec, TractorSim, with_hitch
from processing.config import load_preset
from trials.compare import operator_dial

BANDWIDTHS_HZ = (0.02, 0.04, 0.1, 0.2, 0.3)
DT_S = 0.001


def passes_depth(seed: int, set_depth_mm: float = 400.0) -> tuple[list[np.ndarray], float]:
    """The true depth of each pass in work (mm, at the simulator's 1 kHz) and the rmse to the set depth."""
    cfg = load_preset("mf8480")
    spec = SimSpec(seed=seed, field=FieldSpec(passes=4, length_m=200.0, variation="moderate"))
    od = operator_dial(cfg, spec, "position", set_depth_mm)
    sim = TractorSim(cfg, with_hitch(spec, "position", od.dial))
    by: dict[int, list[np.ndarray]] = {}
    while not sim.finished:
        tr = sim.advance(250)
        m = (tr.pass_index >= 0) & (tr.along_m >= 15.0) & tr.lowered_cmd
        for p in np.unique(tr.pass_index[m]).tolist():
            by.setdefault(int(p), []).append(tr.depth_mm[m & (tr.pass_index == p)])
    out = [np.concatenate(v) for _k, v in sorted(by.items())]
    allv = np.concatenate(out)
    return out, float(np.sqrt(np.mean((allv - set_depth_mm) ** 2)))


def shares(passes: list[np.ndarray]) -> tuple[float, dict[float, float]]:
    """(the depth's variance about each pass's mean, mm^2; the share of it below each bandwidth)."""
    num = {f: 0.0 for f in BANDWIDTHS_HZ}
    tot = 0.0
    n = 0
    for d in passes:
        x = d[::10] - d.mean()  # 100 Hz is plenty below 0.3 Hz
        f, pxx = welch(x, fs=100.0, nperseg=min(x.size, 6000), detrend="constant")
        df = f[1] - f[0]
        var = float(np.sum(pxx) * df)
        tot += var * x.size
        n += x.size
        for b in BANDWIDTHS_HZ:
            num[b] += float(np.sum(pxx[f <= b]) * df) * x.size
    return tot / n, {b: num[b] / tot for b in BANDWIDTHS_HZ}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seeds", default="1,2,3,4,5")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    rows = []
    for s in (int(x) for x in a.seeds.split(",")):
        passes, rmse = passes_depth(s)
        var, sh = shares(passes)
        rows.append({"seed": s, "std_mm": math.sqrt(var), "rmse_to_set_mm": rmse, "share_below": sh})
    mean_share = {b: float(np.mean([r["share_below"][b] for r in rows])) for b in BANDWIDTHS_HZ}
    std = float(np.mean([r["std_mm"] for r in rows]))
    rmse = float(np.mean([r["rmse_to_set_mm"] for r in rows]))
    out = {
        "seeds": a.seeds,
        "position_std_within_pass_mm": std,
        "position_rmse_to_set_mm": rmse,
        "bandwidths": [
            {
                "bandwidth_hz": b,
                "share_below": mean_share[b],
                # a perfect controller of that bandwidth: the variance above it stays, the mean is the set depth
                "perfect_std_mm": std * math.sqrt(1.0 - mean_share[b]),
                "perfect_std_ratio": math.sqrt(1.0 - mean_share[b]),
                "perfect_rmse_ratio_to_position": std * math.sqrt(1.0 - mean_share[b]) / rmse,
            }
            for b in BANDWIDTHS_HZ
        ],
    }
    if a.json:
        print(json.dumps(out))
        return
    print(f"position control, seeds {a.seeds}: std within a pass {std:.1f} mm, rmse to set {rmse:.1f} mm")
    print("bandwidth Hz  share below  perfect std mm  std ratio  rmse ratio to position")
    for r in out["bandwidths"]:
        print(f"{r['bandwidth_hz']:>12g}  {r['share_below']:11.3f}  {r['perfect_std_mm']:14.1f}  "
              f"{r['perfect_std_ratio']:9.3f}  {r['perfect_rmse_ratio_to_position']:10.3f}")


if __name__ == "__main__":
    main()
