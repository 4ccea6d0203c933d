"""Model benchmarks: the full chain over arrays, and one scalar control step.

    .venv/bin/python benchmarks/models.py [--json] [--quick]

Figures:
- chain_msamples_per_s: calibrated channels -> forces, weight transfer,
  attitude, depth, slip, power over 1,000,000 samples in numpy (median of
  runs). Target >= 5 million/s.
- control_step_us: one scalar model evaluation + smoothing push + control
  step, as the live controller calls it at 1 kHz. Target <= 20 us.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import median_time_s, parse, report

from processing.chain import Channels, ModelParams, evaluate
from processing.config import load_preset
from processing.control import ControlInputs, ControlLaw, ControlState, control_step
from processing.smoothing import MovingAverage


def chain_rate(n: int, repeats: int) -> float:
    p = ModelParams.from_config(load_preset("mf8480"))
    rng = np.random.default_rng(0)

    def a(m: float, s: float) -> np.ndarray:  # type: ignore[type-arg]
        return rng.normal(m, s, n)

    ch = Channels(
        llp_kn=a(20, 3),
        rlp_kn=a(20, 3),
        ftl_kn=a(-30, 5),
        llr_kn=a(2, 1),
        rlr_kn=a(2, 1),
        alpha_deg=a(13, 2),
        fah_mm=a(930, 5),
        rah_mm=a(715, 5),
        aid_mm=a(400, 20),
        fos_rad_s=a(1.6, 0.05),
        fns_rad_s=a(1.6, 0.05),
        ros_rad_s=a(1.6, 0.05),
        rns_rad_s=a(1.6, 0.05),
        sog_m_s=a(1.39, 0.05),
        fuel_l_h=a(30, 2),
    )
    return n / median_time_s(lambda: evaluate(ch, p), repeats)


def control_step_us(steps: int) -> float:
    cfg = load_preset("mf8480")
    p = ModelParams.from_config(cfg)
    law = ControlLaw.from_config(cfg)
    smooth = MovingAverage(100, 10)
    rng = np.random.default_rng(1)
    aid = (400 + rng.normal(0, 15, steps)).tolist()
    state = ControlState()
    t = time.perf_counter()
    for i in range(steps):
        ch = Channels(
            llp_kn=20.0,
            rlp_kn=20.0,
            ftl_kn=-30.0,
            llr_kn=2.0,
            rlr_kn=2.0,
            alpha_deg=13.0,
            fah_mm=930.0,
            rah_mm=715.0,
            aid_mm=aid[i],
            fos_rad_s=1.6,
            fns_rad_s=1.6,
            ros_rad_s=1.6,
            rns_rad_s=1.6,
            sog_m_s=1.39,
            fuel_l_h=30.0,
        )
        d = evaluate(ch, p)
        v = smooth.push(d.aid_corr_mm)
        depth = smooth.value
        _out, state = control_step(
            law,
            state,
            ControlInputs(
                depth_mm=depth,
                set_depth_mm=400.0,
                work_mode="depth",
                enabled=True,
                lowered=True,
                fault=False,
                new_value=v is not None,
                dt_s=0.01,
            ),
        )
    return (time.perf_counter() - t) / steps * 1e6


def main() -> None:
    args = parse(__doc__ or "")
    n = 200_000 if args.quick else 1_000_000
    rate = chain_rate(n, 3 if args.quick else 7)
    us = control_step_us(20_000 if args.quick else 100_000)
    rows = [
        ("chain_msamples_per_s", rate / 1e6, ">= 5", "PASS" if rate >= 5e6 else "MISS"),
        ("control_step_us", us, "<= 20", "PASS" if us <= 20 else "MISS"),
        ("control_core_share_at_1khz_pct", us * 1000 / 1e6 * 100, "<= 2", "PASS" if us <= 20 else "MISS"),
    ]
    report(f"tlog models ({n:,} samples per chain run)", rows, args.json)


if __name__ == "__main__":
    main()
