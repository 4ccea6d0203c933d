"""The ISOBUS-only tractor profile against the retrofit, on the same simulated field.

    .venv/bin/python benchmarks/isobus_profile.py [--json] [--quick] [--seeds 71,72] [--passes 4] [--length 150]

For each seed, two live recordings, as a user makes them (``tlog record
--source sim --tractor-bus isobus --speed 0``, the hitch commanded by 65090
in both), one with the retrofit profile (pins, links, pots, axle heights,
depth wheel, encoders) and one with ``--profile isobus`` (the tractor's
65093/65096/65097 alone, the hitch map from the simulated calibration drive).
Each is mapped by ``tlog export`` and its 5 m cells' soil-resistance index
correlated with ``tlog sim truth`` (as ``benchmarks/soil_map.py``).

Figures:
- per profile and seed: the passes' mean draught, controller depth, rear slip,
  drawbar power, soil resistance and in-band share, the map's mean
  resistance and its r against the truth;
- ``<figure>_rel_diff_seed<N>``: |isobus - retrofit| / |retrofit| of the
  passes' means (target <= 10 %);
- ``map_rel_diff_<profile>_seed<N>``: the cells' mean |isobus - retrofit| /
  retrofit where both mapped the same cell (target <= 10 %), for the isobus
  profile with the preset's assumed tine compliance (0.85 mm/kN) and
  (``isobus_depth_check``) the same recording mapped again with the
  compliance its depth check gives: the simulated technician's probe
  (``tlog record --sim-depth-check 8 --sim-depth-check-passes 2``: 8 readings
  on the first pass and 8 on the way back, the simulator's tine depth with a
  probe error uniform within +-10 mm) fitted by ``tlog can depth-check``
  (through zero) and passed to ``tlog export --tine-compliance``;
- ``map_mean_rel_diff_<profile>_seed<N>``: |mean isobus - mean retrofit| /
  mean retrofit of the cells both mapped (the map's level, without the
  cells' scatter);
- ``depth_check_compliance_mm_kn_seed<N>`` and its standard error.

The live loop is not deterministic across runs (the 65090 stream's timing
is wall-clock), so a rerun moves the figures a little. Nothing was tuned on
any seed: the profile has no parameter of its own beyond the hitch map,
which is fitted on the simulated calibration drive; the depth check's
procedure (both directions of the first two passes, 8 spots each) was chosen
on seed 71 with 2 passes of 100 m (one direction alone gave -0.25 mm/kN
there: the profile's IID is not corrected for the tractor's pitch).
--quick: seed 71, 2 passes of 60 m.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

FIGS = ("fx_kn_mean", "depth_mm_mean", "slip_rear_mean", "dbp_kw_mean", "soil_resistance_kn", "in_band_share")
TLOG = str(Path(sys.executable).with_name("tlog"))


def _args() -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--json", action="store_true", help="print one JSON object of figures")
    ap.add_argument("--quick", action="store_true", help="one seed, a smaller field")
    ap.add_argument("--seeds", default="71,72")
    ap.add_argument("--passes", type=int, default=4)
    ap.add_argument("--length", type=float, default=150.0)
    return ap.parse_args()


def _run(*cmd: str) -> str:
    r = subprocess.run([TLOG, *cmd], capture_output=True, text=True, check=False)
    if r.returncode != 0:
        raise SystemExit(f"tlog {' '.join(cmd)} failed ({r.returncode}):\n{r.stdout}\n{r.stderr}")
    return r.stdout


def record(work: Path, seed: int, profile: str, passes: int, length: float) -> dict[str, Any]:
    """One profile's recording: its passes' means, its map's cells and r against the truth; on the
    isobus profile, its depth check's fit and the map again with the fitted compliance."""
    from storage.summary_db import PassFilter, list_passes, open_db

    name = f"{profile}_{seed}"
    rec = work / name
    rec.mkdir()
    db = rec / "s.sqlite"
    extra = ["--sim-depth-check", "8", "--sim-depth-check-passes", "2"] if profile == "isobus" else []
    _run("record", "--source", "sim", "--tractor-bus", "isobus", "--profile", profile, "--speed", "0",
         "--seed", str(seed), "--passes", str(passes), "--length", f"{length:g}", "--out", str(rec),
         "--db", str(db), "--no-display", "--no-info", *extra)  # fmt: skip
    rows = list_passes(open_db(str(db)), PassFilter())
    out: dict[str, Any] = {"passes": len(rows)}
    for f in FIGS:
        w = np.array([r["distance_m"] or 0.0 for r in rows])
        v = np.array([np.nan if r[f] is None else r[f] for r in rows], dtype=float)
        ok = np.isfinite(v) & (w > 0)
        out[f] = float(np.sum(v[ok] * w[ok]) / np.sum(w[ok])) if ok.any() else float("nan")
    ex = work / f"exp_{name}"
    _run("export", str(rec), "--out", str(ex), "--format", "gpkg", "--zones", "0")
    out["cells"] = _cells(ex)
    if profile == "isobus":
        fit = json.loads(_run("can", "depth-check", str(rec), str(rec / "depth-check.csv"), "--json"))
        out["depth_check"] = fit
        ex2 = work / f"exp_{name}_depth_check"
        _run("export", str(rec), "--out", str(ex2), "--format", "gpkg", "--zones", "0",
             "--tine-compliance", f"{fit['compliance_mm_kn']:.4f}")  # fmt: skip
        out["cells_depth_check"] = _cells(ex2)
    return out


def _cells(ex: Path) -> dict[str, np.ndarray]:
    import pyogrio
    from pyogrio.raw import read

    gpkg = next(ex.glob("*.gpkg"))
    info = pyogrio.read_info(gpkg, layer="cells")
    _m, _f, _g, data = read(gpkg, layer="cells")
    col = dict(zip(info["fields"], data, strict=True))
    epsg = np.array([int(info["crs"].split(":")[1])])
    return {"e_m": np.asarray(col["e_m"], float), "n_m": np.asarray(col["n_m"], float),
            "k": np.asarray(col["resistance_kn"], float), "epsg": epsg}  # fmt: skip


def truth_r(work: Path, seed: int, passes: int, length: float, cells: dict[str, np.ndarray]) -> float:
    """Pearson r of the cells' resistance against ``tlog sim truth``'s grid at their centres."""
    from scipy.interpolate import griddata

    from fieldsim import FieldSpec
    from processing.geo import to_local
    from processing.maps.projection import from_utm

    tp = work / f"truth_{seed}.geojson"
    if not tp.exists():
        _run("sim", "truth", "--out", str(tp), "--seed", str(seed), "--passes", str(passes), "--length", f"{length:g}")
    grid = [g for g in json.loads(tp.read_text())["features"] if g["properties"]["kind"] == "grid"]
    glon = np.array([g["geometry"]["coordinates"][0] for g in grid])
    glat = np.array([g["geometry"]["coordinates"][1] for g in grid])
    gk = np.array([g["properties"]["soil_resistance_kn"] for g in grid])
    f = FieldSpec()
    lat, lon = from_utm(cells["e_m"], cells["n_m"], int(cells["epsg"][0]))
    cx, cy = to_local(np.asarray(lat), np.asarray(lon), f.origin_lat_deg, f.origin_lon_deg)
    gx, gy = to_local(glat, glon, f.origin_lat_deg, f.origin_lon_deg)
    tv = griddata(np.c_[gx, gy], gk, np.c_[cx, cy], method="linear")
    ok = np.isfinite(tv) & np.isfinite(cells["k"])
    return float(np.corrcoef(cells["k"][ok], tv[ok])[0, 1])


def map_diff(a: dict[str, np.ndarray], b: dict[str, np.ndarray]) -> tuple[float, float, int, float]:
    """(mean |b - a| / a, r between them, cells, |mean b - mean a| / mean a) over the cells both mapped: each of ``b``'s
    cells against ``a``'s nearest, where its centre is within 2.5 m (half a cell)."""
    from scipy.spatial import cKDTree

    oka, okb = np.isfinite(a["k"]) & (a["k"] > 0), np.isfinite(b["k"])
    if oka.sum() < 3 or okb.sum() < 3:
        return float("nan"), float("nan"), 0, float("nan")
    tree = cKDTree(np.c_[a["e_m"][oka], a["n_m"][oka]])
    dist, idx = tree.query(np.c_[b["e_m"][okb], b["n_m"][okb]])
    near = dist <= 2.5
    x, y = a["k"][oka][idx[near]], b["k"][okb][near]
    if x.size < 3:
        return float("nan"), float("nan"), int(x.size), float("nan")
    rel = float(abs(np.mean(y) - np.mean(x)) / np.mean(x))
    return float(np.mean(np.abs(y - x) / x)), float(np.corrcoef(x, y)[0, 1]), int(x.size), rel


def main() -> None:
    args = _args()
    seeds = [71] if args.quick else [int(s) for s in args.seeds.split(",")]
    passes, length = (2, 60.0) if args.quick else (args.passes, args.length)
    rows: list[tuple[str, float, str, str]] = []
    notes: list[str] = []
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        for seed in seeds:
            a = record(work, seed, "retrofit", passes, length)
            b = record(work, seed, "isobus", passes, length)
            fit = b["depth_check"]
            res = {"retrofit": a["cells"], "isobus": b["cells"], "isobus_depth_check": b["cells_depth_check"]}
            rows.append((f"depth_check_compliance_mm_kn_seed{seed}", fit["compliance_mm_kn"], "reported", ""))
            rows.append((f"depth_check_se_mm_kn_seed{seed}", fit["se_mm_kn"], "reported", ""))
            notes.append(f"seed {seed}: the depth check: {fit['readings']} readings, {fit['toml']} "
                         f"+- {fit['se_mm_kn']:.3f} (residual RMS {fit['residual_rms_mm']:.1f} mm)")  # fmt: skip
            for p, cells in res.items():
                rt = truth_r(work, seed, passes, length, cells)
                rows.append((f"r_{p}_seed{seed}", rt, "reported", ""))
                notes.append(f"seed {seed} {p}: map mean {np.nanmean(cells['k']):.2f} kN")
            for p, r in (("retrofit", a), ("isobus", b)):
                notes.append(f"seed {seed} {p}: {r['passes']} passes, " + ", ".join(f"{f} {r[f]:.4g}" for f in FIGS))
            for f in FIGS:
                d = abs(b[f] - a[f]) / abs(a[f]) if a[f] else float("nan")
                rows.append((f"{f}_rel_diff_seed{seed}", d, "<= 0.1", "ok" if d <= 0.1 else "MISS"))
            for p in ("isobus", "isobus_depth_check"):
                md, mr, n, ml = map_diff(a["cells"], res[p])
                rows.append((f"map_rel_diff_{p}_seed{seed}", md, "<= 0.1", "ok" if md <= 0.1 else "MISS"))
                rows.append((f"map_mean_rel_diff_{p}_seed{seed}", ml, "reported", ""))
                rows.append((f"map_r_{p}_vs_retrofit_seed{seed}", mr, "reported", ""))
                notes.append(f"seed {seed} {p}: {n} cells mapped by both it and the retrofit")
    from _common import report

    report("The ISOBUS-only profile against the retrofit (same seed, 65090 hitch command in both)", rows, args.json)
    if not args.json:
        for s in notes:
            print("  " + s, file=sys.stdout)


if __name__ == "__main__":
    main()
