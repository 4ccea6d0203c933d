"""``tlog export``: a field's recordings to the maps an agronomist takes into
GIS or farm software (GeoPackage, GeoTIFF, variogram pictures, ISOXML)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from logger.cli.common import EXIT_FAILED

app = typer.Typer()


@app.command("export")
def export_cmd(
    recordings: Annotated[list[Path], typer.Argument(help="The field's MCAP files or folders of them.")],
    out: Annotated[Path, typer.Option(help="The folder the exports are written into.")],
    formats: Annotated[
        str, typer.Option("--format", help="Comma-separated: gpkg, tif, png (variograms), isoxml.")
    ] = "gpkg,tif,png,isoxml",
    field: Annotated[Optional[str], typer.Option(help="The field's name (default: the recording's).")] = None,
    zones: Annotated[int, typer.Option(help="Management zones (k-means); 0 for none.")] = 3,
    control: Annotated[
        str,
        typer.Option(
            help="Who set the depth: auto (the recording's), tlog, position, draught or mixed. The depth exponent "
            "is fitted under tlog's or position control only (under draught or mixed the depth answers the soil)."
        ),
    ] = "auto",
    rtk_only: Annotated[bool, typer.Option("--rtk-only", help="Drop samples without an RTK fixed position.")] = False,
    global_trim: Annotated[
        bool, typer.Option("--global-trim", help="Trim at +-3 SD of the field's mean (not of each 5 m stretch).")
    ] = False,
    cell_m: Annotated[float, typer.Option(help="Cell length along a pass, m.")] = 5.0,
    grid_m: Annotated[float, typer.Option(help="Surface grid cell, m.")] = 2.0,
    method: Annotated[str, typer.Option(help="auto (kriging, IDW where no variogram) or idw.")] = "auto",
    tine_behind_m: Annotated[
        Optional[float], typer.Option(help="Tine behind the antenna, m (default: the configuration's).")
    ] = None,
    tine_right_m: Annotated[
        Optional[float], typer.Option(help="Tine right of the antenna, m (default: the configuration's).")
    ] = None,
    tine_compliance: Annotated[
        Optional[float],
        typer.Option(
            help="The tine's compliance, mm/kN, where the field has no depth wheel (default: the configuration's "
            "[implement] tine_compliance_mm_kn; `tlog can depth-check` fits it)."
        ),
    ] = None,
    seed: Annotated[int, typer.Option(help="Seed of the variogram sample and the zones.")] = 0,
    isoxml_period_s: Annotated[float, typer.Option(help="ISOXML: one time-log record per this many seconds.")] = 1.0,
) -> None:
    """Map a field from its recordings and write every export into --out."""
    from logger.agronomy.export import FORMATS, export_field
    from processing.maps import MapParams
    from processing.maps.cleaning import CleaningRules

    fmts = [f.strip() for f in formats.split(",") if f.strip()]
    bad = [f for f in fmts if f not in FORMATS]
    if bad:
        raise typer.BadParameter(f"{', '.join(bad)}: formats are {', '.join(FORMATS)}", param_hint="--format")
    if control not in ("auto", "tlog", "position", "draught", "mixed"):
        raise typer.BadParameter(f"{control!r}: auto, tlog, position, draught or mixed", param_hint="--control")
    if method not in ("auto", "idw"):
        raise typer.BadParameter(f"{method!r}: auto or idw", param_hint="--method")
    # the range [implement] tine_compliance_mm_kn takes; NaN would leave every cell without a value
    if tine_compliance is not None and not -5.0 <= tine_compliance <= 20.0:
        raise typer.BadParameter(f"{tine_compliance:g}: a compliance from -5 to 20 mm/kN",
                                 param_hint="--tine-compliance")  # fmt: skip
    params = MapParams(
        control=control, cell_m=cell_m, grid_m=grid_m, zones=zones, seed=seed, method=method,
        cleaning=CleaningRules(rtk_only=rtk_only, local_trim=not global_trim),
    )  # fmt: skip
    lever: dict[str, float] = {
        k: v
        for k, v in (
            ("tine_behind_m", tine_behind_m), ("tine_right_m", tine_right_m),
            ("tine_compliance_mm_kn", tine_compliance),
        )
        if v is not None
    }  # fmt: skip
    rep = export_field(recordings, out, params, fmts, field or "", isoxml_period_s, lever)
    for w in rep.warnings:
        typer.echo(w, err=True)
    m = rep.maps
    typer.echo(f"{rep.passes} pass(es), {rep.samples} samples, {len(m.cells['pass_id'])} cells, EPSG:{m.epsg}")
    typer.echo(f"cleaning: {m.cleaning.describe()}")
    typer.echo(f"exponent: {m.exponent.label}")
    for s in m.surfaces.values():
        typer.echo(f"surface {s.describe()}")
    if m.zones is not None:
        for z in m.zones.stats:
            stats = ", ".join(f"{k} {z.mean[k]:.4g} +- {z.sd[k]:.3g}" for k in m.zones.layers)
            typer.echo(f"zone {z.zone}: {z.area_ha:.2f} ha; {stats}")
    for p in rep.written:
        typer.echo(f"wrote {p}")
    if not rep.written:
        raise typer.Exit(EXIT_FAILED)
