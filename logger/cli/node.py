"""``tlog node``: one node of the live loop as a process of its own (the controller, the recorder)."""

from __future__ import annotations

import signal
import threading
import time
from pathlib import Path
from typing import Annotated, Optional

import typer

from logger.cli.common import (
    EXIT_FAILED,
    CellMOption,
    ConfigOption,
    PassBreakOption,
    RecordDbOption,
    SummaryOption,
    load_config,
    log_console,
    record_options,
    stop_on_signals,
)
from logger.cli.record import print_summary

app = typer.Typer(help="Run one node of the live loop as a process of its own.", no_args_is_help=True)


@app.command("controller")
def node_controller(
    listen: Annotated[Optional[list[str]], typer.Option(help="Zenoh endpoint to listen on.")] = None,
    connect: Annotated[Optional[list[str]], typer.Option(help="Zenoh endpoint to connect to.")] = None,
    tractor: Annotated[Optional[str], typer.Option(help="Tractor id in the key expressions.")] = None,
    config: ConfigOption = None,
    ready_file: Annotated[Optional[Path], typer.Option(help="Touch this file once subscribed.")] = None,
) -> None:
    """The linkage controller alone: subscribes to the chains, publishes valve
    commands, derived state and events, until SIGTERM or Ctrl-C."""
    from logger.runtime.bus import BusConfig, open_session
    from logger.runtime.nodes import ControllerNode
    from logger.runtime.session import tractor_id

    cfg = load_config(config)
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    session = open_session(BusConfig(listen=tuple(listen or ()), connect=tuple(connect or ())))
    node = ControllerNode(session, cfg, tractor or tractor_id(cfg))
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
    pass_break: PassBreakOption = 30.0,
) -> None:
    """The recorder alone: records tlog/<tractor>/** from the bus until SIGTERM,
    Ctrl-C or --duration, with receipt times from the UTC wall clock."""
    from logger.runtime.bus import BusConfig, open_session
    from logger.runtime.clock import UtcClock
    from logger.runtime.record import RecordSession

    cfg = load_config(config)
    opts = record_options(
        out, split_size, split_duration, min_free, flush_interval, fsync, field, operator, db, write_summary, cell_m,
        pass_break,
    )
    stop = threading.Event()
    restore = stop_on_signals(stop)
    session = open_session(BusConfig(tuple(listen or ()), tuple(connect or ())))
    try:
        try:
            rs = RecordSession(session, cfg, tractor, opts, UtcClock(), "bus").start()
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
    finally:
        session.close()
        restore()
    console = log_console()
    print_summary(console, summary)
    if summary.stop_reason or summary.error:
        typer.echo(f"tlog node recorder: {summary.stop_reason or summary.error}", err=True)
        raise typer.Exit(EXIT_FAILED)
