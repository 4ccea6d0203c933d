"""``tlog sources``: the registered sources (entry points of group ``tlog.sources``)
and whether each is usable on this machine."""

from __future__ import annotations

import typer

app = typer.Typer()


@app.command("sources")
def sources_cmd() -> None:
    """The registered sources and whether each is usable on this machine."""
    from logger.runtime.sources import list_sources

    for s in list_sources():
        state = "usable" if s.usable else "NOT usable"
        typer.echo(f"{s.name:8s} {state:10s}  {s.target}  ({s.distribution})  {s.reason}".rstrip())
