"""Soil-resistance maps against the simulator's own field, on seeds nobody tuned on.

    .venv/bin/python benchmarks/soil_map.py [--json] [--quick] [--seeds 71,72] [--hitches tlog,position,draught]

For each seed and hitch: a simulated season (4 passes of 150 m, moderate
large-scale variation, 15 compacted patches per ha of gain 0.3) recorded as
``tlog record`` makes it (logger.offline.simfile), mapped by ``tlog export``
(the hitch control read from the recording: the exponent fitted under tlog's
or the tractor's position control, the study's value under draught control)
and its 5 m cells' soil-resistance index correlated with ``tlog sim truth``'s
grid (the simulator's own resistance at its reference depth and speed,
interpolated linearly to each cell's centre). Seeds 71 and 72 were not used
in writing or tuning anything in the maps or the simulator.
--quick: seed 71, the position hitch, 2 passes of 100 m (a minute or two:
one recording cannot be made in 30 s on this machine).

Figures (Pearson r, 5 m cells against the truth):
- r_<hitch>_seed<N>: per seed and hitch. Targets: >= 0.8 with tlog's hitch
  and the tractor's position hitch, >= 0.7 under draught control (or the
  export says why it cannot: the exponent is then the study's).
- r_min_tlog_position: the smallest of the tlog and position rows.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

import numpy as np


def _args() -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--json", action="store_true", help="print one JSON object of figures")
    ap.add_argument("--quick", action="store_true", help="one seed, one hitch, a smaller field")
    ap.add_argument("--seeds", default="71,72")
    ap.add_argument("--hitches", default="tlog,position,draught")
    return ap.parse_args()


def cell_r(work: Path, seed: int, hitch: str, passes: int, length_m: float) -> tuple[float, int, str]:
    """(r of the 5 m cells against the truth, cells compared, the export's exponent line)."""
    import pyogrio
    from pyogrio.raw import read
    from scipy.interpolate import griddata
    from typer.testing import CliRunner

    from fieldsim import FieldSpec, HitchSpec, SimSpec, SoilSpec
    from logger.agronomy.feed import open_summary_log
    from logger.cli import app
    from logger.cli.common import default_dial
    from logger.offline.simfile import write_simulated_recording
    from logger.runtime.record import RecordOptions
    from processing.config import load_preset
    from processing.geo import to_local
    from processing.maps.projection import from_utm
    from storage.mcap_io import WriterOptions
    from storage.recording import SplitPolicy

    cfg = load_preset("mf8480")
    runner = CliRunner()
    truth_path = work / f"truth_{seed}.geojson"
    r = runner.invoke(app, ["sim", "truth", "--out", str(truth_path), "--seed", str(seed), "--passes", str(passes),
                            "--length", str(length_m), "--patches-per-ha", "15", "--patch-gain", "0.3"])  # fmt: skip
    assert r.exit_code == 0, r.output
    grid = [g for g in json.loads(truth_path.read_text())["features"] if g["properties"]["kind"] == "grid"]
    glon = np.array([g["geometry"]["coordinates"][0] for g in grid])
    glat = np.array([g["geometry"]["coordinates"][1] for g in grid])
    gk = np.array([g["properties"]["soil_resistance_kn"] for g in grid])
    spec = SimSpec(
        seed=seed,
        field=FieldSpec(passes=passes, length_m=length_m),
        soil=SoilSpec(patches_per_ha=15.0, patch_gain=0.3),
        hitch=HitchSpec(mode=hitch, dial=default_dial(cfg, hitch, cfg.control.set_depth_mm)),  # type: ignore[arg-type]
    )
    rec = work / f"rec_{seed}_{hitch}"
    opts = RecordOptions(
        rec, split=SplitPolicy(duration_ns=4000 * 10**9), writer=WriterOptions(fsync=False), min_free_bytes=0,
        field_name="f", db=str(rec / "live.sqlite"), summary_log=open_summary_log,
    )  # fmt: skip
    write_simulated_recording(cfg, spec, 3600.0, opts)
    ex = work / f"exp_{seed}_{hitch}"
    r = runner.invoke(app, ["export", str(rec), "--out", str(ex), "--format", "gpkg", "--zones", "0"])
    assert r.exit_code == 0, r.output
    line = next((ln for ln in r.output.splitlines() if ln.startswith("exponent:")), "")
    info = pyogrio.read_info(ex / "f.gpkg", layer="cells")
    _m, _f, _g, data = read(ex / "f.gpkg", layer="cells")
    col = dict(zip(info["fields"], data, strict=True))
    lat, lon = from_utm(col["e_m"], col["n_m"], int(info["crs"].split(":")[1]))
    f = spec.field
    cx, cy = to_local(np.asarray(lat), np.asarray(lon), f.origin_lat_deg, f.origin_lon_deg)
    gx, gy = to_local(glat, glon, f.origin_lat_deg, f.origin_lon_deg)
    tv = griddata(np.c_[gx, gy], gk, np.c_[cx, cy], method="linear")
    res = np.asarray(col["resistance_kn"], dtype=float)
    ok = np.isfinite(tv) & np.isfinite(res)
    return float(np.corrcoef(res[ok], tv[ok])[0, 1]), int(ok.sum()), line


def main() -> None:
    args = _args()
    seeds = [71] if args.quick else [int(s) for s in args.seeds.split(",")]
    hitches = ["position"] if args.quick else args.hitches.split(",")
    passes, length = (2, 100.0) if args.quick else (4, 150.0)
    rows, notes = [], []
    with tempfile.TemporaryDirectory() as tmp:
        for seed in seeds:
            for hitch in hitches:
                r, n, line = cell_r(Path(tmp), seed, hitch, passes, length)
                target = 0.7 if hitch in ("draught", "mixed") else 0.8
                rows.append((f"r_{hitch}_seed{seed}", r, f">= {target:g}", "ok" if r >= target else "MISS"))
                notes.append(f"seed {seed} {hitch}: {n} cells; {line}")
    main_rows = [v for name, v, _t, _x in rows if not name.startswith(("r_draught", "r_mixed"))]
    if main_rows:
        rows.append(("r_min_tlog_position", min(main_rows), ">= 0.8", "ok" if min(main_rows) >= 0.8 else "MISS"))
    from _common import report

    report("Soil-resistance 5 m cells against the simulator's truth (held-out seeds)", rows, args.json)
    if not args.json:
        for s in notes:
            print("  " + s, file=sys.stdout)


if __name__ == "__main__":
    main()
