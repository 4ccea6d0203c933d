"""``tlog sync`` and ``tlog fleet``: store and forward to the office, the fleet's
state, and its access-control rules."""

from __future__ import annotations

import json
import os
import time
from pathlib import Path
from typing import Annotated, Optional

import typer
from rich.console import Console
from rich.table import Table

from logger.cli.common import EXIT_FAILED, PasswordFileOption, TlsRootOption, UserOption, tractor_bus_config

app = typer.Typer()
fleet_app = typer.Typer(help="The fleet: its state at the office, its access-control rules.", no_args_is_help=True)


@app.command("sync")
def sync_cmd(
    connect: Annotated[list[str], typer.Option(help="The office router's endpoint (or the appliance's bus).")],
    user: UserOption = None,
    password_file: PasswordFileOption = None,
    tractor: Annotated[Optional[str], typer.Option(help="Tractor id (default: --user).")] = None,
    out: Annotated[Path, typer.Option(help="The tractor's recording folder.")] = Path("recordings"),
    db: Annotated[Optional[str], typer.Option(help="Its summary database (default: OUT/tlog.sqlite).")] = None,
    tls_root_ca: TlsRootOption = None,
    wait: Annotated[float, typer.Option(help="Seconds to wait for the link to the office.")] = 10.0,
    settle: Annotated[
        float, typer.Option(help="An unfinalised file untouched this many seconds counts as finished.")
    ] = 120.0,
    recheck: Annotated[bool, typer.Option(help="Offer every file again, even those the office confirmed.")] = False,
    fmt: Annotated[str, typer.Option("--format", help="text or json")] = "text",
) -> None:
    """Send the office what it does not have: finished passes and cells (upserted:
    sending twice gives one row), and recording files in checksummed chunks
    (resumed where a cut left them). Exit 0 when the office is complete, 1 otherwise."""
    from logger.fleet.sync import SyncClient
    from logger.runtime.bus import open_session
    from storage.summary_db import DEFAULT_DB_NAME

    name = tractor or user
    if name is None:
        raise typer.BadParameter("--tractor or --user is needed")
    bc = tractor_bus_config(name, None, connect, user, password_file, tls_root_ca)
    session = open_session(bc)
    try:
        end = time.monotonic() + wait
        while not list(session.info.routers_zid()) and time.monotonic() < end:
            time.sleep(0.1)
        time.sleep(0.3)  # the office's sync server's declaration reaches this session
        client = SyncClient(session, name, out, db or str(out / DEFAULT_DB_NAME), settle_s=settle, recheck=recheck)
        rep = client.run()
        client.close()
    finally:
        session.close()
    if fmt == "json":
        typer.echo(json.dumps(rep.as_dict()))
    else:
        typer.echo(
            f"tlog sync {name}: {rep.passes_sent} of {rep.passes_local} pass(es) sent ({rep.passes_inserted} new, "
            f"{rep.passes_updated} updated, {rep.passes_unchanged} unchanged); {rep.files_local} file(s): "
            f"{rep.files_sent} sent ({rep.files_resumed} resumed, {rep.bytes_sent / 1e6:.1f} MB at "
            f"{rep.mb_s:.1f} MB/s), {rep.files_have} already there, {rep.files_live} held live at the office"
        )
        for e in rep.errors:
            typer.echo(f"  {e}", err=True)
        typer.echo("office complete" if rep.complete else
                   f"office NOT complete: {rep.pending_files} file(s), {rep.pending_passes} pass(es) waiting")
    if not rep.complete:
        raise typer.Exit(EXIT_FAILED)


@fleet_app.command("status")
def status_cmd(
    db: Annotated[
        Optional[str], typer.Option(help="The office database (default: $TLOG_DB).")
    ] = None,
    connect: Annotated[Optional[list[str]], typer.Option(help="The office router: ask the tractors now.")] = None,
    user: Annotated[str, typer.Option(help="The office's Zenoh user (with --connect).")] = "office",
    password_file: PasswordFileOption = None,
    tls_root_ca: TlsRootOption = None,
    fmt: Annotated[str, typer.Option("--format", help="table or json")] = "table",
) -> None:
    """Per tractor: link, last seen, files and passes waiting to sync, and the
    newest pass at the office."""
    from logger.fleet.config import Credentials, TlsFiles, office_bus
    from logger.fleet.status import STATUS_COLUMNS, fleet_status, status_rows
    from logger.runtime.bus import open_session
    from storage.fleet_db import open_office_db

    url = db or os.environ.get("TLOG_DB")
    if not url:
        raise typer.BadParameter("--db (the office database) or $TLOG_DB is needed")
    engine = open_office_db(url)
    session = None
    if connect:
        if password_file is None:
            raise typer.BadParameter("--connect needs --password-file (the office's password)")
        tls = TlsFiles(root_ca=tls_root_ca) if tls_root_ca else None
        session = open_session(office_bus(connect, Credentials.from_file(user, password_file), tls))
        time.sleep(0.5)
    try:
        rows = fleet_status(engine, session)
    finally:
        if session is not None:
            session.close()
        engine.dispose()
    if fmt == "json":
        typer.echo(json.dumps([r.as_dict() for r in rows]))
        return
    t = Table(title="tlog fleet status", title_justify="left")
    for c in STATUS_COLUMNS:
        t.add_column(c, no_wrap=True, justify="left" if c in ("tractor", "link", "last seen") else "right")
    for cells in status_rows(rows):
        t.add_row(*cells)
    Console(width=max(Console().width, 150)).print(t)
    if not rows:
        typer.echo("no tractor has been heard at the office yet")


@fleet_app.command("acl")
def acl_cmd(
    users: Annotated[Path, typer.Option(help="The users file (user:password a line).")],
    office: Annotated[Optional[list[str]], typer.Option(help="Office users, repeatable (default: office).")] = None,
) -> None:
    """Print the fleet's access-control rules (JSON5 for `tlog node router --acl`):
    every user of the users file but the office's is a tractor."""
    from logger.fleet.config import fleet_acl_for_users, read_users

    typer.echo(json.dumps(fleet_acl_for_users(read_users(users), office or ["office"]), indent=1))
