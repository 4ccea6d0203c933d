"""``tlog node``: one node of the live loop as a process of its own (the
controller, the recorder, the sources), and the fleet's (the router, the office node)."""

from __future__ import annotations

import signal
import threading
import time
from pathlib import Path
from typing import Annotated, Optional

import typer
from rich.console import Console

from logger.cli.common import (
    EXIT_FAILED,
    CellMOption,
    ConfigOption,
    PasswordFileOption,
    RecordDbOption,
    SummaryOption,
    SyncEveryOption,
    TlsRootOption,
    UserOption,
    load_config,
    record_options,
    start_fleet_agent,
    stop_fleet_agent,
    stop_on_signals,
    tractor_bus_config,
)
from logger.cli.record import print_summary
from storage.recording import SplitPolicy

app = typer.Typer(help="Run one node of the live loop as a process of its own.", no_args_is_help=True)


@app.command("controller")
def node_controller(
    listen: Annotated[Optional[list[str]], typer.Option(help="Zenoh endpoint to listen on.")] = None,
    connect: Annotated[Optional[list[str]], typer.Option(help="Zenoh endpoint to connect to.")] = None,
    tractor: Annotated[Optional[str], typer.Option(help="Tractor id in the key expressions.")] = None,
    config: ConfigOption = None,
    ready_file: Annotated[Optional[Path], typer.Option(help="Touch this file once subscribed.")] = None,
    user: UserOption = None,
    password_file: PasswordFileOption = None,
    tls_root_ca: TlsRootOption = None,
) -> None:
    """The linkage controller alone: subscribes to the chains, publishes valve
    commands, derived state and events, until SIGTERM or Ctrl-C."""
    from logger.runtime.bus import open_session
    from logger.runtime.nodes import ControllerNode
    from logger.runtime.session import tractor_id

    cfg = load_config(config)
    name = tractor or tractor_id(cfg)
    bc = tractor_bus_config(name, listen, connect, user, password_file, tls_root_ca)
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    session = open_session(bc)
    node = ControllerNode(session, cfg, name)
    if ready_file is not None:
        ready_file.write_text("ready\n")
    try:
        while not stop.wait(0.2):
            pass
    except KeyboardInterrupt:
        pass
    finally:
        node.close()
        session.close()
    typer.echo(
        f"controller: {node.core.counts['blocks']} blocks, {node.core.counts['commands']} commands, "
        f"rejected {dict(node.rejected)}"
    )


@app.command("recorder")
def node_recorder(
    out: Annotated[Path, typer.Option(help="Folder for the recording's files.")] = Path("recordings"),
    tractor: Annotated[str, typer.Option(help="Tractor id in the key expressions.")] = "mf8480",
    config: Annotated[Optional[Path], typer.Option(help="Tractor configuration to attach.")] = None,
    listen: Annotated[Optional[list[str]], typer.Option(help="Zenoh endpoint to listen on.")] = None,
    connect: Annotated[Optional[list[str]], typer.Option(help="Zenoh endpoint to connect to.")] = None,
    duration: Annotated[Optional[float], typer.Option(help="Seconds to record (default: until stopped).")] = None,
    split_size: Annotated[Optional[str], typer.Option(help="Start a new file after this size.")] = None,
    split_duration: Annotated[Optional[str], typer.Option(help="Start a new file after this long.")] = None,
    min_free: Annotated[str, typer.Option(help="Stop, file finished, below this free space.")] = "1GiB",
    flush_interval: Annotated[float, typer.Option(help="Seconds a message may wait in memory.")] = 0.5,
    fsync: Annotated[bool, typer.Option(help="fdatasync the file every flush interval.")] = True,
    field: Annotated[str, typer.Option(help="Field name, into the metadata.")] = "",
    operator: Annotated[str, typer.Option(help="Operator, into the metadata.")] = "",
    ready_file: Annotated[Optional[Path], typer.Option(help="Write this file once subscribed.")] = None,
    db: RecordDbOption = None,
    write_summary: SummaryOption = True,
    cell_m: CellMOption = 5.0,
    user: UserOption = None,
    password_file: PasswordFileOption = None,
    tls_root_ca: TlsRootOption = None,
    sync_every: SyncEveryOption = 60.0,
) -> None:
    """The recorder alone: records tlog/<tractor>/** from the bus until SIGTERM,
    Ctrl-C or --duration, with receipt times from the UTC wall clock. With
    --user and --password-file, the fleet agent beside it and `tlog sync` to the
    office every --sync-every seconds and whenever the link comes back."""
    from logger.runtime.bus import open_session
    from logger.runtime.clock import UtcClock
    from logger.runtime.record import RecordSession

    cfg = load_config(config)
    opts = record_options(
        out, split_size, split_duration, min_free, flush_interval, fsync, field, operator, db, write_summary, cell_m
    )
    bc = tractor_bus_config(tractor, listen, connect, user, password_file, tls_root_ca)
    stop = threading.Event()
    restore = stop_on_signals(stop)
    session = open_session(bc)
    agent = None
    try:
        try:
            rs = RecordSession(session, cfg, tractor, opts, UtcClock(), "bus")
            agent = start_fleet_agent(session, tractor, rs, user, sync_every)
            rs.start()
        except (RuntimeError, OSError) as exc:
            typer.echo(f"tlog node recorder: {exc}", err=True)
            raise typer.Exit(EXIT_FAILED) from None
        if ready_file is not None:
            ready_file.write_text(str(rs.sink.files[0]) + "\n")
        t_end = time.monotonic() + duration if duration is not None else None
        while not stop.wait(0.1) and not rs.stopped:
            if t_end is not None and time.monotonic() >= t_end:
                break
        summary = rs.stop()
        console = Console()
        stop_fleet_agent(agent, console)
    finally:
        session.close()
        restore()
    print_summary(console, summary)
    if summary.stop_reason or summary.error:
        typer.echo(f"tlog node recorder: {summary.stop_reason or summary.error}", err=True)
        raise typer.Exit(EXIT_FAILED)


@app.command("sources")
def node_sources(
    source: Annotated[
        Optional[list[str]],
        typer.Option(help="Where the samples come from, repeatable (board, nmea, can; default: [inputs])."),
    ] = None,
    source_option: Annotated[
        Optional[list[str]],
        typer.Option("--source-option", help="SOURCE.KEY=VALUE for a source (over its [inputs.SOURCE] table)."),
    ] = None,
    config: ConfigOption = None,
    tractor: Annotated[Optional[str], typer.Option(help="Tractor id in the key expressions.")] = None,
    listen: Annotated[Optional[list[str]], typer.Option(help="Zenoh endpoint to listen on.")] = None,
    connect: Annotated[Optional[list[str]], typer.Option(help="Zenoh endpoint to connect to.")] = None,
    user: UserOption = None,
    password_file: PasswordFileOption = None,
    tls_root_ca: TlsRootOption = None,
) -> None:
    """The hardware sources alone: every chain calibrated, checked and published
    (and valve commands applied where a source takes them), without the controller
    or the recorder, until SIGTERM or Ctrl-C (the appliance's tlog-sources unit)."""
    from logger.cli.record import _source_options
    from logger.runtime.session import LiveSession, open_sources, tractor_id

    cfg = load_config(config)
    names = source or list(cfg.inputs)
    if not names or "sim" in names:
        typer.echo("tlog node sources: name hardware sources (--source, or [inputs] tables); "
                   "the simulated tractor runs with `tlog record` or `tlog sim run`", err=True)
        raise typer.Exit(2)
    name = tractor or tractor_id(cfg)
    bc = tractor_bus_config(name, listen, connect, user, password_file, tls_root_ca)
    sources = open_sources(cfg, names, _source_options(source_option or []))
    stop = threading.Event()
    restore = stop_on_signals(stop)
    try:
        with LiveSession(cfg, sources, bus_config=bc, tractor=name, controller=False) as live:
            live.start()
            while not stop.wait(0.2) and not live.finished():
                pass
            live.stop_sources()
            error = live.error
    finally:
        restore()
    if error is not None:
        typer.echo(f"tlog node sources: {error!r}", err=True)
        raise typer.Exit(EXIT_FAILED)


@app.command("router")
def node_router(
    listen: Annotated[list[str], typer.Option(help="Endpoint to listen on, repeatable (tcp/0.0.0.0:7447, tls/...).")],
    users: Annotated[
        Optional[Path], typer.Option(help="The users file: user:password a line (Zenoh's usrpwd dictionary).")
    ] = None,
    acl: Annotated[
        Optional[Path],
        typer.Option(help="Access-control rules (JSON5, Zenoh's access_control); default: the fleet's, from --users."),
    ] = None,
    connect: Annotated[
        Optional[list[str]], typer.Option(help="Router to connect to (a tractor's: the office's).")
    ] = None,
    tractor: Annotated[
        Optional[str], typer.Option(help="Run as this tractor's own router (the appliance's bus, uplink to the office)")
    ] = None,
    user: UserOption = None,
    password_file: PasswordFileOption = None,
    tls_cert: Annotated[Optional[Path], typer.Option(help="The router's TLS certificate (PEM).")] = None,
    tls_key: Annotated[Optional[Path], typer.Option(help="Its private key (PEM).")] = None,
    tls_root_ca: TlsRootOption = None,
    tls_mtls: Annotated[bool, typer.Option(help="Ask clients for certificates too (mutual TLS).")] = False,
    ready_file: Annotated[Optional[Path], typer.Option(help="Write this file once listening.")] = None,
) -> None:
    """A Zenoh router in this process, until SIGTERM or Ctrl-C: the office's
    (users and passwords, access control, no multicast scouting, TLS optional),
    or with --tractor a tractor appliance's own (see the README's fleet section)."""
    from logger.fleet.config import Credentials, RouterOptions, TlsFiles
    from logger.fleet.router import FleetRouter

    creds = None
    if user is not None or password_file is not None:
        if user is None or password_file is None:
            raise typer.BadParameter("--user and --password-file go together")
        creds = Credentials.from_file(user, password_file)
    tls = None
    if tls_cert or tls_key or tls_root_ca or tls_mtls:
        tls = TlsFiles(root_ca=tls_root_ca, cert=tls_cert, key=tls_key, mtls=tls_mtls)
    opts = RouterOptions(tuple(listen), users, acl, tls, tuple(connect or ()), tractor, creds)
    stop = threading.Event()
    restore = stop_on_signals(stop)
    try:
        with FleetRouter(opts) as r:
            role = f"tractor {tractor}'s router" if tractor else "office router"
            typer.echo(f"{role} {r.zid} listening on {', '.join(listen)}")
            if ready_file is not None:
                ready_file.write_text(r.zid + "\n")
            while not stop.wait(0.2):
                pass
    finally:
        restore()


@app.command("office")
def node_office(
    connect: Annotated[list[str], typer.Option(help="The office router's endpoint.")],
    password_file: Annotated[Path, typer.Option("--password-file", help="File holding --user's password.")],
    out: Annotated[Path, typer.Option(help="Folder of the fleet's recordings (a folder per tractor).")] = Path("fleet"),
    db: Annotated[
        Optional[str], typer.Option(help="The office database: a SQLAlchemy URL (PostgreSQL) or path; none: files only")
    ] = None,
    user: Annotated[str, typer.Option(help="The office's Zenoh user.")] = "office",
    tls_root_ca: TlsRootOption = None,
    split_duration: Annotated[str, typer.Option(help="Start a new live file after this long.")] = "1h",
    ready_file: Annotated[Optional[Path], typer.Option(help="Write this file once subscribed.")] = None,
) -> None:
    """The office node, until SIGTERM or Ctrl-C: every tractor's live stream into
    OUT/<tractor>/live (a tractor heard for the first time is picked up), and the
    sync server: passes and cells into the database, files into OUT/<tractor>/synced."""
    from logger.cli.common import parse_duration
    from logger.fleet.config import Credentials, TlsFiles, office_bus
    from logger.fleet.office import OfficeNode
    from logger.runtime.bus import open_session

    bc = office_bus(connect, Credentials.from_file(user, password_file),
                    TlsFiles(root_ca=tls_root_ca) if tls_root_ca else None)
    split = SplitPolicy(duration_ns=int(parse_duration(split_duration) * 1e9))
    stop = threading.Event()
    restore = stop_on_signals(stop)
    session = open_session(bc)
    try:
        node = OfficeNode(session, out, db, split=split)
        typer.echo(f"office node: {out} and {db or 'no database'}, via {', '.join(connect)}")
        if ready_file is not None:
            ready_file.write_text("ready\n")
        while not stop.wait(0.2):
            pass
        node.close()
    finally:
        session.close()
        restore()
    s = node.stats
    typer.echo(
        f"office node: {s.tractors} tractor(s), {s.live_messages} live messages, {s.passes_written} pass(es) "
        f"written, {s.files_synced} file(s) synced, {s.sync_errors} bad sync request(s)"
    )
    if s.last_error:
        typer.echo(f"office node: last error: {s.last_error}", err=True)
