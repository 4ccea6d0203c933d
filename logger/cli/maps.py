"""``tlog map``: the passes' cells as a map, coloured by a layer."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Annotated, Optional

import typer
from rich.console import Console

from logger.cli.common import EXIT_FAILED
from logger.cli.db import DbOption, db_target, open_engine, time_arg

app = typer.Typer()


@app.command("map")
def map_cmd(
    out: Annotated[Path, typer.Option(help="The map: .geojson, .html or .png.")],
    layer: Annotated[str, typer.Option(help="What to map (see --help for the layers).")] = "soil-resistance",
    field: Annotated[Optional[str], typer.Option(help="The passes of this field.")] = None,
    pass_ids: Annotated[Optional[list[int]], typer.Option("--pass", help="This pass (repeatable).")] = None,
    since: Annotated[Optional[str], typer.Option(help="Passes starting at or after (UTC).")] = None,
    until: Annotated[Optional[str], typer.Option(help="Passes starting before (UTC).")] = None,
    db: DbOption = None,
) -> None:
    """A map of the passes' cells, coloured by a layer: soil-resistance,
    draught, specific-draught, depth, depth-error, slip, fuel, altitude, pitch,
    roughness, sinkage."""
    from logger.agronomy.exports import write_geojson, write_html, write_png
    from logger.agronomy.maps import LAYERS, map_data
    from storage.summary_db import PassFilter, cells_for, list_passes

    if layer not in LAYERS:
        raise typer.BadParameter(f"{layer!r}: layers are {', '.join(LAYERS)}", param_hint="--layer")
    suffix = out.suffix.lower()
    if suffix not in (".geojson", ".json", ".html", ".png"):
        raise typer.BadParameter(f"{out}: the map is written as .geojson, .html or .png", param_hint="--out")
    engine = open_engine(db)
    err = Console(stderr=True)
    t0 = time.perf_counter()
    with err.status("reading the cells", spinner="dots"):
        rows = list_passes(
            engine,
            PassFilter(field, time_arg(since, "--since"), time_arg(until, "--until"), ids=tuple(pass_ids or ())),
        )
        if pass_ids:
            found = {r["id"] for r in rows}
            absent = [i for i in pass_ids if i not in found]
            if absent:
                typer.echo(f"no pass {', '.join(map(str, absent))} in {db_target(db)}", err=True)
                raise typer.Exit(EXIT_FAILED)
        if not rows:
            typer.echo("no passes match: nothing to map", err=True)
            raise typer.Exit(EXIT_FAILED)
        cells = cells_for(engine, [r["id"] for r in rows])
        width = {r["id"]: (r["area_ha"] * 10_000.0 / r["distance_m"]) if r["distance_m"] else 3.0 for r in rows}
        data = map_data(cells, width, layer)
    no_gnss = [r["id"] for r in rows if r["gnss_fixes"] == 0]
    if no_gnss:
        err.print(
            f"pass(es) {', '.join(map(str, no_gnss))} have no GNSS position: not on the map",
            highlight=False,
            soft_wrap=True,
        )
    if not len(data):
        typer.echo("no cell has a position: nothing to map", err=True)
        raise typer.Exit(EXIT_FAILED)
    title = f"tlog: {layer}" + (f", field {field}" if field else "") + f", {len(rows)} pass(es)"
    with err.status(f"writing {out}", spinner="dots"):
        if suffix in (".geojson", ".json"):
            extra = {
                r["id"]: {"field": r["field"], "pass_number": r["number"], "work_mode": r["work_mode"]} for r in rows
            }
            n = write_geojson(data, out, extra)
        elif suffix == ".html":
            n = write_html(data, out, title)
        else:
            n = write_png(data, out, title)
    Console().print(
        f"{n} cells of {len(rows)} pass(es) -> {out} ({time.perf_counter() - t0:.2f} s)"
        + (f"; {data.unplaced} cells without a position left out" if data.unplaced else ""),
        highlight=False,
    )
