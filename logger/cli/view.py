"""``tlog view``: a recording in Rerun."""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Annotated, Optional

import typer

app = typer.Typer()


@app.command("view")
def view_cmd(
    file: Annotated[Path, typer.Argument(help="A tlog recording.")],
    pass_id: Annotated[Optional[int], typer.Option("--pass", help="Only this pass (its pass events' id).")] = None,
    out: Annotated[Optional[Path], typer.Option(help="Write this .rrd file instead of opening the viewer.")] = None,
    foxglove: Annotated[
        Optional[Path],
        typer.Option(
            "--foxglove",
            help="Write a copy for Foxglove instead: every GNSS fix also as foxglove.LocationFix on gnss/location "
            "(its Map panel), for recordings made before tlog wrote it.",
        ),
    ] = None,
) -> None:
    """Open the recording in Rerun, laid out to read: time series of forces,
    depth and band, pitch, slip, power, fuel and the valve command, events as a
    log, the GNSS track on a map. Without a display (or with --out) it writes
    an .rrd file (`rerun FILE.rrd` opens it)."""
    from logger.offline.view import write_rrd
    from storage.mcap_scan import NotMcapError

    if not file.exists():
        typer.echo(f"{file}: no such file", err=True)
        raise typer.Exit(2)
    if foxglove is not None:
        _foxglove(file, foxglove)
        return
    display = bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))
    target = out if out is not None else (None if display else file.with_suffix(".rrd"))
    t = time.perf_counter()
    try:
        stats = write_rrd(file, target, pass_id, spawn=target is None)
    except (NotMcapError, ValueError) as exc:
        typer.echo(str(exc), err=True)
        raise typer.Exit(2) from None
    wall = time.perf_counter() - t
    where = f"wrote {target}" if target is not None else "opened in the Rerun viewer"
    typer.echo(
        f"{file}: {stats.messages} messages, {stats.samples} samples, {stats.events} events, "
        f"{stats.fixes} GNSS fixes in {wall:.1f} s; {where}"
    )


def _foxglove(file: Path, dst: Path) -> None:
    from logger.offline.foxglove import with_location

    if dst.resolve() == file.resolve():
        typer.echo("--foxglove: write the copy to another file", err=True)
        raise typer.Exit(2)
    try:
        rep = with_location(file, dst)
    except Exception as exc:  # not an MCAP, cut off: said, nothing half-written kept
        dst.unlink(missing_ok=True)
        typer.echo(f"{file}: {exc}", err=True)
        raise typer.Exit(2) from None
    if rep.had_location:
        typer.echo(f"wrote {dst}: {rep.messages} messages; the file has gnss/location already (nothing added)")
        return
    typer.echo(
        f"wrote {dst}: {rep.messages} messages copied, {rep.added} LocationFix added on gnss/location"
        f" ({rep.without_position} fixes without a position, {rep.undecodable} undecodable, not drawn)"
    )
