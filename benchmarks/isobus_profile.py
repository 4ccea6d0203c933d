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
  profile with the preset's assumed tine compliance (0.85 mm/kN) and with
  the compliance a depth check would give (``isobus_calibrated``: IID(alpha),
  uncorrected for attitude as the profile has it, less the retrofit's depth
  wheel against the draught, through zero, on the *other* seed; with one
  seed, its own).

The live loop is not deterministic across runs (the 65090 stream's timing
is wall-clock), so a rerun moves the figures a little. Nothing was tuned on
any seed: the profile has no parameter of its own beyond the hitch map,
which is fitted on the simulated calibration drive.
--quick: seed 71, 2 passes of 100 m.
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


def record(
    work: Path, seed: int, profile: str, passes: int, length: float, compliance_mm_kn: float | None = None
) -> dict[str, Any]:
    """One profile's recording: its passes' means, its map's cells and r against the truth;
    ``compliance_mm_kn``: ``[implement] tine_compliance_mm_kn`` in place of the preset's."""
    import re

    from processing.config import preset_text
    from storage.summary_db import PassFilter, list_passes, open_db

    name = f"{profile}_{seed}" + ("" if compliance_mm_kn is None else "_calibrated")
    rec = work / name
    rec.mkdir()
    db = rec / "s.sqlite"
    extra: list[str] = []
    if compliance_mm_kn is not None:
        cfg = work / f"{name}.toml"
        cfg.write_text(re.sub(r"(?m)^tine_compliance_mm_kn\s*=.*$", f"tine_compliance_mm_kn = {compliance_mm_kn:.4f}",
                              preset_text("mf8480")))  # fmt: skip
        extra = ["--config", str(cfg)]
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
    out["compliance_mm_kn"] = depth_check(rec)
    return out


def depth_check(rec: Path) -> float:
    """The compliance a depth check gives the isobus profile: IID(alpha) (no attitude
    correction, as the profile has it) less the depth wheel, against the draught, least
    squares through zero over the samples in work (mm/kN; NaN without a depth wheel)."""
    import schemas
    from processing.config import load_preset
    from schemas import pb
    from storage.mcap_io import read_messages

    iid = load_preset("mf8480").linkage.iid_mm
    x, y = [], []
    for f in sorted(rec.glob("*.mcap")):
        for m in read_messages(f):
            if m.topic.endswith("/derived/state"):
                d = schemas.decode(pb.DerivedState, m.data)
                if d.lowered and np.isfinite(d.aid_mm) and np.isfinite(d.alpha_deg) and np.isfinite(d.fx_kn):
                    x.append(d.fx_kn)
                    y.append(float(np.polynomial.polynomial.polyval(d.alpha_deg, iid)) - d.aid_mm)
    xa, ya = np.array(x), np.array(y)
    return float(np.sum(xa * ya) / np.sum(xa * xa)) if xa.size > 100 else float("nan")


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


def map_diff(a: dict[str, np.ndarray], b: dict[str, np.ndarray]) -> tuple[float, float, int]:
    """(mean |b - a| / a, r between them, cells) over the cells both mapped: each of ``b``'s
    cells against ``a``'s nearest, where its centre is within 2.5 m (half a cell)."""
    from scipy.spatial import cKDTree

    oka, okb = np.isfinite(a["k"]) & (a["k"] > 0), np.isfinite(b["k"])
    if oka.sum() < 3 or okb.sum() < 3:
        return float("nan"), float("nan"), 0
    tree = cKDTree(np.c_[a["e_m"][oka], a["n_m"][oka]])
    dist, idx = tree.query(np.c_[b["e_m"][okb], b["n_m"][okb]])
    near = dist <= 2.5
    x, y = a["k"][oka][idx[near]], b["k"][okb][near]
    if x.size < 3:
        return float("nan"), float("nan"), int(x.size)
    return float(np.mean(np.abs(y - x) / x)), float(np.corrcoef(x, y)[0, 1]), int(x.size)


def main() -> None:
    args = _args()
    seeds = [71] if args.quick else [int(s) for s in args.seeds.split(",")]
    passes, length = (2, 100.0) if args.quick else (args.passes, args.length)
    rows: list[tuple[str, float, str, str]] = []
    notes: list[str] = []
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        retro = {seed: record(work, seed, "retrofit", passes, length) for seed in seeds}
        for i, seed in enumerate(seeds):
            a = retro[seed]
            # the compliance a depth check would give: from the retrofit's depth wheel on another seed
            other = seeds[(i + 1) % len(seeds)]
            res = {
                "retrofit": a,
                "isobus": record(work, seed, "isobus", passes, length),
                "isobus_calibrated": record(work, seed, "isobus", passes, length, retro[other]["compliance_mm_kn"]),
            }
            notes.append(f"seed {seed}: isobus_calibrated uses tine_compliance_mm_kn "
                         f"{retro[other]['compliance_mm_kn']:.3f}, fitted on seed {other}'s retrofit depth wheel")
            for p, r in res.items():
                rt = truth_r(work, seed, passes, length, r["cells"])
                rows.append((f"r_{p}_seed{seed}", rt, "reported", ""))
                notes.append(f"seed {seed} {p}: {r['passes']} passes, " + ", ".join(
                    f"{f} {r[f]:.4g}" for f in FIGS) + f", map mean {np.nanmean(r['cells']['k']):.2f} kN")  # fmt: skip
            b = res["isobus"]
            for f in FIGS:
                d = abs(b[f] - a[f]) / abs(a[f]) if a[f] else float("nan")
                rows.append((f"{f}_rel_diff_seed{seed}", d, "<= 0.1", "ok" if d <= 0.1 else "MISS"))
            for p in ("isobus", "isobus_calibrated"):
                md, mr, n = map_diff(a["cells"], res[p]["cells"])
                rows.append((f"map_rel_diff_{p}_seed{seed}", md, "<= 0.1", "ok" if md <= 0.1 else "MISS"))
                rows.append((f"map_r_{p}_vs_retrofit_seed{seed}", mr, "reported", ""))
                notes.append(f"seed {seed} {p}: {n} cells mapped by both it and the retrofit")
    from _common import report

    report("The ISOBUS-only profile against the retrofit (same seed, 65090 hitch command in both)", rows, args.json)
    if not args.json:
        for s in notes:
            print("  " + s, file=sys.stdout)


if __name__ == "__main__":
    main()
