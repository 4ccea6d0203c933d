"""``tlog gnss``: GNSS receivers, NMEA 0183 captures."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from logger.cli.common import EXIT_FAILED, EXIT_USAGE, strict_json

app = typer.Typer(help="GNSS receivers: NMEA 0183 captures.", no_args_is_help=True)


@app.command("import")
def gnss_import(
    file: Annotated[Path, typer.Argument(help="A capture of NMEA 0183 lines.")],
    out: Annotated[Optional[Path], typer.Option(help="Write the fixes as a tlog recording (MCAP).")] = None,
    fmt: Annotated[str, typer.Option("--format", help="jsonl: one JSON object per fix on stdout.")] = "jsonl",
    tractor: Annotated[str, typer.Option(help="Tractor id for the MCAP key expressions.")] = "mf8480",
) -> None:
    """Decode a capture the way the serial source does; rejected lines are
    reported on stderr with their line numbers."""
    from logger.offline.gnss_import import import_fixes

    if fmt != "jsonl":
        typer.echo(f"unknown format {fmt!r}: use jsonl", err=True)
        raise typer.Exit(EXIT_USAGE)
    try:
        lines = file.read_bytes().decode("ascii", errors="replace").splitlines()
    except OSError as exc:
        typer.echo(f"{file}: {exc}", err=True)
        raise typer.Exit(EXIT_FAILED) from None
    n, dec = import_fixes(lines, out, tractor, lambda d: typer.echo(strict_json(d)))
    for line_no, why in dec.rejected:
        typer.echo(f"{file}:{line_no}: rejected: {why}", err=True)
    counts = ", ".join(f"{k} {v}" for k, v in sorted(dec.counts.items()))
    typer.echo(f"{file}: {n} fixes from {len(lines)} lines ({counts})" + (f" -> {out}" if out else ""), err=True)
