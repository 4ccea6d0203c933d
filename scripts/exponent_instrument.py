"""Is the commanded linkage angle an instrument for the depth exponent under
the tractor's draught control? On the simulator's draught-controlled fields:
the correlation of the EHR's command with ln of the soil's own resistance,
and the exponent an instrumented fit (the command as the instrument for
ln depth) and a plain fit (ln draught on ln depth) give, against the
simulator's own (2.88). Seeds 73 and 74 were not used in writing or tuning.

    .venv/bin/python scripts/exponent_instrument.py [--seeds 73,74] [--json]

Samples: the simulator's 1 kHz truth in work (in a pass, 15 m past its
start, deeper than 100 mm). About two minutes a seed.
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from fieldsim.rig import SimRig
from logger.cli.common import sim_spec
from processing.config import load_preset


def measure(seed: int, passes: int = 3, length_m: float = 150.0) -> dict[str, float]:
    """The figures of one draught-controlled field."""
    cfg = load_preset("mf8480")
    rig = SimRig(cfg, sim_spec(cfg, seed, passes, length_m, "draught"))
    names = ("pass_index", "along_m", "depth_mm", "fx_kn", "soil_k")
    cols: dict[str, list[np.ndarray]] = {k: [] for k in names}
    cmd: list[np.ndarray] = []
    while not rig.finished:
        tr, _raws = rig.advance()
        for k in names:
            cols[k].append(np.asarray(getattr(tr, k)))
        # the EHR's command (the simulator's own state: tlog never sees it)
        cmd.append(np.full(tr.t_ns.size, float(rig.sim.hitch._work_target)))
    c = {k: np.concatenate(v) for k, v in cols.items()}
    z = np.concatenate(cmd)
    w = (c["pass_index"] >= 0) & (c["along_m"] > 15.0) & (c["depth_mm"] > 100.0) & (c["fx_kn"] > 0.0)
    y, x, u, z = np.log(c["fx_kn"][w]), np.log(c["depth_mm"][w]), np.log(c["soil_k"][w]), z[w]
    return {
        "seed": float(seed),
        "samples": float(w.sum()),
        "r_command_ln_soil": float(np.corrcoef(z, u)[0, 1]),
        "exponent_instrumented": float(np.cov(z, y)[0, 1] / np.cov(z, x)[0, 1]),
        "exponent_plain": float(np.cov(y, x)[0, 1] / np.var(x, ddof=1)),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seeds", default="73,74")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    rows = [measure(int(s)) for s in args.seeds.split(",")]
    if args.json:
        print(json.dumps(rows))
        return
    print("seed  r(command, ln soil)  instrumented  plain  (the simulator's own: 2.88)")
    for r in rows:
        print(f"{r['seed']:4.0f}  {r['r_command_ln_soil']:+19.2f}  {r['exponent_instrumented']:12.2f}  "
              f"{r['exponent_plain']:5.2f}")


if __name__ == "__main__":
    main()
