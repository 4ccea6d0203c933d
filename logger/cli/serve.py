"""``tlog serve``: the agronomists' web app over the summary database."""

from __future__ import annotations

import contextlib
from pathlib import Path
from typing import Annotated, Any, Optional

import typer

from logger.cli.db import DbOption, db_target

app = typer.Typer()
serve_app = typer.Typer(invoke_without_command=True)
users_app = typer.Typer(no_args_is_help=True, help="The office's web users: each a read-only token of its own.")
app.add_typer(serve_app, name="serve")
serve_app.add_typer(users_app, name="users")

UsersFile = Annotated[Path, typer.Option("--users", envvar="TLOG_SERVE_USERS",
                                         help="The users file (tokens stored hashed).")]  # fmt: skip


@serve_app.callback()
def serve_cmd(
    ctx: typer.Context,
    db: DbOption = None,
    listen: Annotated[
        str, typer.Option(help="HOST:PORT to listen on; beyond loopback it needs --token, --token-file or --users.")
    ] = "127.0.0.1:8765",
    recordings: Annotated[
        Optional[Path], typer.Option(help="Folder of the MCAP files (a pass's time series), searched by name.")
    ] = None,
    token: Annotated[
        Optional[str], typer.Option(help="Every request must carry it (Bearer, or the page's sign-in).")
    ] = None,
    token_file: Annotated[Optional[Path], typer.Option(help="The token, from the first line of a file.")] = None,
    users: Annotated[
        Optional[Path], typer.Option(help="The users file (`tlog serve users add`): every request needs a user's "
                                     "token; each is logged with its user.", envvar="TLOG_SERVE_USERS")
    ] = None,
    season_start: Annotated[
        str, typer.Option(help="When a season (work campaign) starts, MM-DD (UTC); 01-01: the calendar year.",
                          envvar="TLOG_SEASON_START")
    ] = "01-01",
) -> None:
    """Serve the web app: fields, maps, passes, comparisons and exports, read-only
    over the summary database (SQLite or PostgreSQL); Ctrl-C stops it."""
    if ctx.invoked_subcommand is not None:
        return
    import logging
    import sys

    from logger.agronomy.web.server import build, options_for, run

    target = db_target(db)
    # a ServeError (a TlogError) reaches the app's handler: its message and exit 2
    from processing.fields import SeasonRule

    opts = options_for(target, listen, recordings, token, token_file, users)
    opts.season = SeasonRule.parse(season_start)
    web = build(opts)
    if opts.token or opts.users is not None:  # the access log: one line per request, on stderr
        h = logging.StreamHandler(sys.stderr)
        h.setFormatter(logging.Formatter("%(asctime)s tlog serve: %(message)s"))
        acc = logging.getLogger("tlog.serve.access")
        acc.addHandler(h)
        acc.setLevel(logging.INFO)

    def ready(server: Any) -> None:
        port = opts.port
        with contextlib.suppress(AttributeError, IndexError, OSError):  # the port bound, when 0 was asked
            port = int(server.servers[0].sockets[0].getsockname()[1])
        host = f"[{opts.host}]" if ":" in opts.host else opts.host
        where = f" (recordings in {recordings})" if recordings else ""
        typer.echo(f"tlog serve: http://{host}:{port}/ over {target}{where}; Ctrl-C stops it")

    run(opts, web, ready)


@users_app.command("add")
def users_add(name: str, users: UsersFile) -> None:
    """Add a user: prints its token, once (the file keeps only its SHA-256)."""
    from logger.agronomy.web.users import add_user

    typer.echo(add_user(users, name))


@users_app.command("revoke")
def users_revoke(name: str, users: UsersFile) -> None:
    """Revoke a user's token: the server refuses it (401) from the next request."""
    from logger.agronomy.web.users import revoke_user

    revoke_user(users, name)
    typer.echo(f"user {name}: token revoked")


@users_app.command("list")
def users_list(users: UsersFile) -> None:
    """The users, when each was added and revoked."""
    from logger.agronomy.web.users import read_users

    for n, u in sorted(read_users(users).items()):
        revoked = f"\trevoked {u['revoked_utc']}" if u.get("revoked_utc") else ""
        typer.echo(f"{n}\tadded {u.get('added_utc') or '?'}{revoked}")
