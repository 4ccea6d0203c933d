"""``tlog reindex``: the pass summaries and map cells rebuilt from the MCAP files."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console

from logger.cli.common import EXIT_FAILED, CellMOption
from logger.cli.db import DbOption, console_out, db_target, mcap_files, open_engine

app = typer.Typer()


@app.command("reindex")
def reindex_cmd(
    files: Annotated[list[Path], typer.Argument(help="MCAP files or folders of them (a session's files together).")],
    db: DbOption = None,
    cell_m: CellMOption = 5.0,
    quiet: Annotated[bool, typer.Option("--quiet", help="No progress bar.")] = False,
) -> None:
    """Rebuild the pass summaries and map cells of recordings from their MCAP
    files. Idempotent: unchanged passes are left as they are."""
    from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn

    from logger.agronomy.reindex import reindex

    paths = mcap_files(files)
    missing = [p for p in paths if not p.exists()]
    for p in missing:
        typer.echo(f"{p}: no such file", err=True)
    paths = [p for p in paths if p.exists()]
    if not paths:
        typer.echo("nothing to reindex", err=True)
        raise typer.Exit(EXIT_FAILED)
    engine = open_engine(db, must_exist=False)
    err = Console(stderr=True, width=None if Console(stderr=True).is_terminal else 200)
    t0 = time.perf_counter()
    total = sum(p.stat().st_size for p in paths)
    done: dict[str, int] = {}
    with Progress(
        TextColumn("{task.description}"), BarColumn(), TimeRemainingColumn(), console=err, disable=quiet, transient=True
    ) as prog:
        task = prog.add_task("reindexing", total=total)

        def progress(path: str, at: int, size: int) -> None:
            done[path] = at
            prog.update(task, completed=sum(done.values()), description=f"reindexing {Path(path).name}")

        report = reindex(engine, paths, cell_m, progress)
    wall = time.perf_counter() - t0
    c = report.counts
    console = console_out()
    for f in report.files:
        for w in f.warnings:
            err.print(f"warning: {w}", highlight=False, soft_wrap=True)
        if f.error:
            err.print(f"error: {f.error}", highlight=False, soft_wrap=True)
    console.print(
        f"{len(paths)} file(s), {report.recorded_s:.0f} s recorded, in {wall:.2f} s: {report.passes} pass(es), "
        f"{report.cells} cells; {c.inserted} new, {c.updated} updated, {c.unchanged} unchanged, "
        f"{c.deleted} removed -> {db_target(db)}",
        highlight=False,
        soft_wrap=True,
    )
    if missing or any(f.error for f in report.files):
        raise typer.Exit(EXIT_FAILED)
