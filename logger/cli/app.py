"""The ``tlog`` command: every command group's Typer app mounted in one place,
and the one handler that turns a :class:`~processing.errors.TlogError` into
its message on stderr and exit code 2."""

from __future__ import annotations

from typing import Annotated, Any, Optional

import typer
from typer.core import TyperGroup

from logger.cli import (
    can,
    config,
    export,
    field,
    fleet,
    gnss,
    info,
    maps,
    node,
    passes,
    record,
    reindex,
    replay,
    serve,
    sim,
    sources,
    verify,
    view,
)
from logger.cli.common import EXIT_USAGE
from processing import __version__
from processing.errors import TlogError


class TlogGroup(TyperGroup):
    """The root group: a TlogError from any command ends it with its message and exit 2."""

    def invoke(self, ctx: Any) -> Any:
        try:
            return super().invoke(ctx)
        except TlogError as exc:
            where = " ".join(p for p in ("tlog", ctx.invoked_subcommand) if p)
            text = str(exc)
            # a message that already names its file or command stands as it is
            typer.echo(text if text.startswith(("invalid configuration", where)) else f"{where}: {text}", err=True)
            raise typer.Exit(EXIT_USAGE) from None


app = typer.Typer(
    name="tlog",
    cls=TlogGroup,
    help="tlog: data logging and linkage depth control for draught cultivation.",
    no_args_is_help=True,
    add_completion=False,
)


def _version(value: bool) -> None:
    if value:
        typer.echo(f"tlog {__version__}")
        raise typer.Exit()


@app.callback()
def main(
    version: Annotated[
        Optional[bool],
        typer.Option("--version", callback=_version, is_eager=True, help="Print the version and exit."),
    ] = None,
) -> None:
    """tlog: data logging and linkage depth control for draught cultivation."""


# top-level commands: their modules' apps merged in (no group name)
for _m in (record, info, replay, verify, view, reindex, maps, export, serve, sources, fleet):
    app.add_typer(_m.app)
# command groups
app.add_typer(config.app, name="config")
app.add_typer(node.app, name="node")
app.add_typer(sim.app, name="sim")
app.add_typer(passes.app, name="passes")
app.add_typer(field.app, name="field")
app.add_typer(gnss.app, name="gnss")
app.add_typer(fleet.fleet_app, name="fleet")
app.add_typer(can.app, name="can")


def run() -> None:
    """Console-script entry point."""
    app()
