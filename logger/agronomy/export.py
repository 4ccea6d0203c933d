"""``tlog export``'s work: a field's recordings to its maps, every export
written into one folder:

- ``<name>.gpkg``: cells, surface points, zones and the provenance table;
- ``surfaces/<surface>.tif`` (value and standard error) and ``surfaces/zones.tif``;
- ``variograms/<surface>.png``;
- ``TASKDATA/`` (ISOXML: TASKDATA.XML, TLG00001.XML, TLG00001.BIN);
- ``provenance.json``: the cleaning and its counts, the exponent, each
  surface's method and variogram, the zones (what every export names too).
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from logger.agronomy.exports import write_geopackage, write_geotiffs, write_taskdata, write_variogram_png
from logger.agronomy.samples import read_recordings, recording_files
from processing.isobus_inputs import NOT_COMPUTED_LABELS, not_computed
from processing.maps import FieldMaps, MapParams, map_field
from processing.maps.resistance import CONTROLS

FORMATS = ("gpkg", "tif", "png", "isoxml")


@dataclass
class ExportReport:
    """What was written, and what was noticed on the way."""

    maps: FieldMaps
    written: list[Path] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    samples: int = 0
    passes: int = 0


def params_from_config(config: object | None, base: MapParams) -> MapParams:
    """The implement's width, tines, lever arm and D497 speed term (its type) and the antenna's height from a
    recording's configuration."""
    imp = getattr(config, "implement", None)
    tractor = getattr(config, "tractor", None)
    if imp is None or tractor is None:
        return base
    return replace(
        base,
        width_m=float(imp.width_m),
        tines=int(imp.tines),
        tine_behind_m=float(imp.tine_behind_antenna_m),
        tine_right_m=float(imp.tine_right_of_antenna_m),
        antenna_height_m=float(tractor.antenna_height_m),
        speed_term=imp.speed_term,
        tine_compliance_mm_kn=float(getattr(imp, "tine_compliance_mm_kn", base.tine_compliance_mm_kn)),
    )


def control_of(metadata: dict[str, str], config: object | None) -> tuple[str, str]:
    """(who set the depth of a recording's passes, how that is known): the
    simulated tractor's hitch where the recording says it; else tlog's
    controller where the recording's configuration started it enabled; else
    the tractor's own draught control (where the exponent is not fitted)."""
    hitch = metadata.get("sim_hitch", "")
    if hitch in CONTROLS:
        return hitch, "the simulated tractor's hitch (the recording's sim_hitch)"
    control = getattr(config, "control", None)
    if control is not None and bool(getattr(control, "enabled", False)):
        return "tlog", "tlog's controller was enabled (the recording's configuration)"
    return "draught", "assumed: the tractor's own draught control (tlog's controller was not enabled)"


def export_field(
    paths: Sequence[str | os.PathLike[str]],
    out_dir: str | os.PathLike[str],
    params: MapParams | None = None,
    formats: Sequence[str] = FORMATS,
    name: str = "",
    isoxml_period_s: float = 1.0,
    overrides: dict[str, Any] | None = None,
) -> ExportReport:
    """Read the recordings, map the field, write each export asked for;
    ``overrides`` (MapParams fields) win over the recording's configuration."""
    bad = [f for f in formats if f not in FORMATS]
    if bad:
        raise ValueError(f"unknown export format(s) {', '.join(bad)} (formats: {', '.join(FORMATS)})")
    base = params or MapParams()
    rf = read_recordings(recording_files(paths), base.cell_m)
    p = replace(params_from_config(rf.config, base), **(overrides or {}))
    if p.control == "auto":
        control, how = control_of(rf.metadata, rf.config)
        p = replace(p, control=control)
        rf.warnings.append(f"hitch control: {control} ({how})")
    missing = not_computed(rf.config) if rf.config is not None else {}
    if missing:
        # the isobus profile: the maps' depth is IID from the hitch map less the compliance; no pitch, sinkage, ...
        rf.warnings.append(
            "tractor profile isobus: not computed: "
            + "; ".join(f"{NOT_COMPUTED_LABELS.get(k, k)} ({why})" for k, why in missing.items() if k != "dzr_kn")
        )
    maps = map_field(rf.samples, p)
    field_name = name or rf.metadata.get("field", "") or "field"
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rep = ExportReport(maps, warnings=list(rf.warnings), samples=len(rf.samples), passes=len(rf.passes))
    stem = "".join(c if c.isalnum() or c in "-_" else "_" for c in field_name)
    if "gpkg" in formats:
        path = out / f"{stem}.gpkg"
        write_geopackage(maps, path)
        rep.written.append(path)
    if "tif" in formats:
        rep.written.extend(write_geotiffs(maps, out / "surfaces"))
    if "png" in formats:
        for sname, s in maps.surfaces.items():
            rep.written.append(write_variogram_png(s, out / "variograms" / f"{sname}.png"))
    if "isoxml" in formats:
        tdir = out / "TASKDATA"
        write_taskdata(rf.samples, maps, tdir, field_name=field_name, period_s=isoxml_period_s)
        rep.written.extend(sorted(tdir.iterdir()))
    prov = out / "provenance.json"
    doc = {
        **maps.provenance(),
        "cleaning_counts": maps.cleaning.counts,
        "zones": [
            {"zone": z.zone, "area_ha": z.area_ha, "mean": z.mean, "sd": z.sd}
            for z in (maps.zones.stats if maps.zones else [])
        ],
        "field": field_name,
        "tractor_profile": rf.config.tractor.profile if rf.config is not None else "",
        "not_computed": missing,
        "passes": rep.passes,
        "samples": rep.samples,
    }
    prov.write_text(json.dumps(doc, indent=2, allow_nan=True) + "\n", encoding="utf-8")
    rep.written.append(prov)
    return rep
