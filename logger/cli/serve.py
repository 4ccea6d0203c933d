"""``tlog serve``: the agronomists' web app over the summary database."""

from __future__ import annotations

import contextlib
from pathlib import Path
from typing import Annotated, Any, Optional

import typer

from logger.cli.db import DbOption, db_target

app = typer.Typer()


@app.command("serve")
def serve_cmd(
    db: DbOption = None,
    listen: Annotated[
        str, typer.Option(help="HOST:PORT to listen on; beyond loopback it needs --token or --token-file.")
    ] = "127.0.0.1:8765",
    recordings: Annotated[
        Optional[Path], typer.Option(help="Folder of the MCAP files (a pass's time series), searched by name.")
    ] = None,
    token: Annotated[
        Optional[str], typer.Option(help="Every request must carry it (Bearer, or the page's sign-in).")
    ] = None,
    token_file: Annotated[Optional[Path], typer.Option(help="The token, from the first line of a file.")] = None,
) -> None:
    """Serve the web app: fields, maps, passes, comparisons and exports, read-only
    over the summary database (SQLite or PostgreSQL); Ctrl-C stops it."""
    from logger.agronomy.web.server import build, options_for, run

    target = db_target(db)
    # a ServeError (a TlogError) reaches the app's handler: its message and exit 2
    opts = options_for(target, listen, recordings, token, token_file)
    web = build(opts)

    def ready(server: Any) -> None:
        port = opts.port
        with contextlib.suppress(AttributeError, IndexError, OSError):  # the port bound, when 0 was asked
            port = int(server.servers[0].sockets[0].getsockname()[1])
        host = f"[{opts.host}]" if ":" in opts.host else opts.host
        where = f" (recordings in {recordings})" if recordings else ""
        typer.echo(f"tlog serve: http://{host}:{port}/ over {target}{where}; Ctrl-C stops it")

    run(opts, web, ready)
