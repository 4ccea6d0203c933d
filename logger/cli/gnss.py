"""``tlog gnss``: GNSS receivers, NMEA 0183 captures."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from logger.cli.common import EXIT_FAILED, EXIT_USAGE, StartOption, start_ns_of, strict_json

app = typer.Typer(help="GNSS receivers: NMEA 0183 captures.", no_args_is_help=True)


@app.command("import")
def gnss_import(
    file: Annotated[Path, typer.Argument(help="A capture of NMEA 0183 lines.")],
    out: Annotated[Optional[Path], typer.Option(help="Write the fixes as a tlog recording (MCAP).")] = None,
    fmt: Annotated[str, typer.Option("--format", help="jsonl: one JSON object per fix on stdout.")] = "jsonl",
    tractor: Annotated[str, typer.Option(help="Tractor id for the MCAP key expressions.")] = "mf8480",
    start: StartOption = None,
) -> None:
    """Decode a capture the way the serial source does; rejected lines are
    reported on stderr with their line numbers. The recording's times are the
    fixes' UTC times (--start anchors the first elsewhere); times that go
    backwards or repeat are counted, and the command says what it did."""
    from logger.offline.gnss_import import LineReader, import_fixes
    from logger.offline.timeline import Timeline

    if fmt != "jsonl":
        typer.echo(f"unknown format {fmt!r}: use jsonl", err=True)
        raise typer.Exit(EXIT_USAGE)
    tl = Timeline(start_ns_of(start))
    try:
        fh = open(file, "rb")  # noqa: SIM115 - closed below
    except OSError as exc:
        typer.echo(f"{file}: {exc}", err=True)
        raise typer.Exit(EXIT_FAILED) from None
    reader = LineReader(fh)
    try:
        with fh:
            n, dec = import_fixes(reader, out, tractor, lambda d: typer.echo(strict_json(d)), tl)
    except OSError as exc:
        typer.echo(f"{file}:{reader.line}: {exc}", err=True)
        raise typer.Exit(EXIT_FAILED) from None
    except Exception as exc:  # whatever else a file can hold: one line, never a traceback
        typer.echo(f"{file}:{reader.line}: cannot import: {exc}", err=True)
        raise typer.Exit(EXIT_USAGE) from None
    bad = sorted([*dec.rejected, *((k, "line longer than 4096 bytes") for k in reader.overlong)])
    for line_no, why in bad:
        typer.echo(f"{file}:{line_no}: rejected: {why}", err=True)
    total = dec.rejected_total + reader.overlong_total
    if total > len(bad):
        typer.echo(f"{file}: ... and {total - len(bad)} more rejected lines", err=True)
    if not reader.line:
        typer.echo(f"{file}: empty: no lines, nothing imported" + (f" ({out} not written)" if out else ""), err=True)
        return
    counts = ", ".join(f"{k} {v}" for k, v in sorted(dec.counts.items()))
    written = out if out is not None and n else None
    typer.echo(
        f"{file}: {n} fixes from {reader.line} lines ({counts})"
        + (f" -> {written}" if written else (f" ({out} not written: no fixes)" if out else "")),
        err=True,
    )
    for note in tl.notes("fixes"):
        typer.echo(f"  {note}", err=True)
