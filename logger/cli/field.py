"""``tlog field import|list``: field boundaries, and the fields with their seasons."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated, Any, Optional

import typer
from rich.table import Table

from logger.cli.common import EXIT_FAILED, strict_json
from logger.cli.db import DbOption, console_out, db_target, open_engine

app = typer.Typer(help="Field boundaries, and the fields with their seasons.", no_args_is_help=True)

SeasonStart = Annotated[
    str, typer.Option(help="When a season (work campaign) starts, MM-DD (UTC); 01-01: the calendar year.",
                      envvar="TLOG_SEASON_START")
]  # fmt: skip


def _engine(db: str | None) -> Any:
    """The summary database, and at the office its own tables too (PostGIS: the boundary's geometry)."""
    engine = open_engine(db, must_exist=False)
    from storage import fleet_db
    from storage.summary_db import DatabaseError

    if fleet_db.is_office(engine):
        try:
            engine.dispose()
            engine = fleet_db.open_office_db(db_target(db))
        except DatabaseError as exc:
            typer.echo(str(exc), err=True)
            raise typer.Exit(EXIT_FAILED) from None
    return engine


@app.command("import")
def field_import(
    file: Annotated[Path, typer.Argument(help="GeoJSON, GeoPackage, Shapefile (any vector file GDAL reads) or "
                                              "ISOXML (TASKDATA.XML, or its folder).")],
    name: Annotated[str, typer.Option(help="The field's name (a field of that name gets this boundary).")],
    farm: Annotated[str, typer.Option(help="The farm it belongs to (ISOXML: its FRM, unless given).")] = "",
    partfield: Annotated[
        Optional[str], typer.Option(help="ISOXML: only the partfield (PFD) with this designator or id.")
    ] = None,
    db: DbOption = None,
) -> None:
    """Import a field's boundary (reprojected to WGS84), then place every pass in the field whose boundary
    holds most of its track (a pass outside every boundary is in none, and is listed so)."""
    from logger.agronomy.fields import BoundaryFileError, read_boundary, read_isoxml
    from processing.fields import BoundaryError
    from storage import summary_db as sdb

    try:
        if partfield is not None:
            p = file if file.suffix.upper() == ".XML" else file / "TASKDATA.XML"
            got = read_isoxml(p, partfield)
        else:
            got = read_boundary(file)
    except (BoundaryFileError, BoundaryError) as exc:
        typer.echo(f"tlog field import: {exc}", err=True)
        raise typer.Exit(EXIT_FAILED) from None
    for why in got.skipped:
        typer.echo(f"tlog field import: left out: {why}", err=True)
    engine = _engine(db)
    with sdb.transaction(engine) as conn:
        fid = sdb.set_boundary(conn, name, got.wkt, farm or got.farm, f"{got.kind}: {got.source}")
        placed = sdb.assign_fields(conn)
    (row,) = [r for r in sdb.list_field_rows(engine) if r["id"] == fid]
    typer.echo(f"field {name} (id {fid}{', farm ' + row['farm'] if row['farm'] else ''}): {got.polygons} "
               f"polygon(s) from {got.kind} ({got.crs}), {row['boundary_area_ha']:.3f} ha")  # fmt: skip
    here = (placed.by_field or {}).get(name, 0)
    typer.echo(f"{placed.passes} passes placed by where they ran: {here} in {name}, {placed.outside} outside every "
               f"boundary, {placed.changed} moved")  # fmt: skip


def _fmt(v: Any, spec: str) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    return format(v, spec)


@app.command("list")
def field_list(
    db: DbOption = None,
    season_start: SeasonStart = "01-01",
    as_json: Annotated[bool, typer.Option("--json", help="One JSON object (units in the keys).")] = False,
) -> None:
    """The fields: farm, boundary area, the area their passes worked, and each season's passes."""
    from logger.agronomy.web.queries import list_fields
    from processing.fields import BoundaryError, SeasonRule

    try:
        rule = SeasonRule.parse(season_start)
    except BoundaryError as exc:
        raise typer.BadParameter(str(exc), param_hint="--season-start") from None
    rows = list_fields(_engine(db), rule)
    if as_json:
        keep = ("id", "name", "label", "farm", "boundary", "area_ha", "worked_area_ha", "passes", "seasons")
        typer.echo(strict_json({"season_rule": rule.describe(), "fields": [{k: f[k] for k in keep} for f in rows]}))
        return
    t = Table(title=f"Fields (seasons: {rule.describe()})")
    for c in ("id", "field", "farm", "boundary ha", "worked ha", "passes", "seasons (passes, worked ha)"):
        t.add_column(c, justify="left" if c in ("field", "farm", "seasons (passes, worked ha)") else "right")
    for f in rows:
        seasons = ", ".join(f"{s['season']}: {s['passes']} ({s['worked_area_ha']:.2f})" for s in f["seasons"])
        t.add_row(str(f["id"]), f["label"], f["farm"] or "-", _fmt(f["area_ha"], ".3f"),
                  _fmt(f["worked_area_ha"], ".3f"), str(f["passes"]), seasons or "-")  # fmt: skip
    console_out().print(t)



