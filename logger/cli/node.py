"""``tlog node``: one node of the live loop as a process of its own: the
controller, the recorder, a sensor node (the simulated tractor or hardware
sources), the valve side. ``tlog record --processes`` runs them under its
supervisor (:mod:`logger.runtime.supervisor`); each stops cleanly on SIGTERM
(exit 0) and, supervised, by itself when the supervisor is gone."""

from __future__ import annotations

import contextlib
import dataclasses
import json
import signal
import threading
import time
from pathlib import Path
from typing import Annotated, Any, Optional

import typer

from logger.cli.common import (
    EXIT_FAILED,
    CellMOption,
    ConfigOption,
    LiftOption,
    PassBreakOption,
    RecordDbOption,
    StopOption,
    SummaryOption,
    load_config,
    log_console,
    record_options,
    sim_spec,
    stop_on_signals,
    with_control,
)
from logger.cli.record import print_summary

app = typer.Typer(help="Run one node of the live loop as a process of its own.", no_args_is_help=True)

ListenOption = Annotated[Optional[list[str]], typer.Option(help="Zenoh endpoint to listen on.")]
ConnectOption = Annotated[Optional[list[str]], typer.Option(help="Zenoh endpoint to connect to.")]
ReadyOption = Annotated[Optional[Path], typer.Option(help="Write this file once subscribed and publishing.")]
ModeOption = Annotated[Optional[str], typer.Option(help="Work mode at the start: work-rate, fuel or depth.")]
DepthOption = Annotated[Optional[float], typer.Option("--set-depth", help="Set depth at the start, mm.")]
Mono0Option = Annotated[
    Optional[int],
    typer.Option(help="The session's start, monotonic ns (simulated time runs from it; a restarted node goes on)."),
]


def _serve(stop: threading.Event) -> None:
    """SIGTERM and Ctrl-C set ``stop``; so does the supervisor's going away."""
    from logger.runtime.supervisor import watch_parent

    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    watch_parent(stop.set)


def _ready(path: Path | None, text: str = "ready\n") -> None:
    if path is not None:
        tmp = path.with_suffix(path.suffix + ".tmp")
        tmp.write_text(text)
        tmp.replace(path)


def _bus(listen: list[str] | None, connect: list[str] | None) -> Any:
    from logger.runtime.bus import BusConfig, open_session

    return open_session(BusConfig(listen=tuple(listen or ()), connect=tuple(connect or ())))


@app.command("controller")
def node_controller(
    listen: ListenOption = None,
    connect: ConnectOption = None,
    tractor: Annotated[Optional[str], typer.Option(help="Tractor id in the key expressions.")] = None,
    config: ConfigOption = None,
    mode: ModeOption = None,
    set_depth: DepthOption = None,
    ready_file: ReadyOption = None,
) -> None:
    """The linkage controller alone: subscribes to the chains, publishes valve
    commands, derived state and events, until SIGTERM or Ctrl-C."""
    from logger.runtime.nodes import ControllerNode
    from logger.runtime.session import tractor_id

    cfg = with_control(load_config(config), mode, set_depth)
    stop = threading.Event()
    _serve(stop)
    session = _bus(listen, connect)
    node = ControllerNode(session, cfg, tractor or tractor_id(cfg))
    _ready(ready_file)
    try:
        while not stop.wait(0.2):
            pass
    finally:
        node.close()
        session.close()
    typer.echo(
        f"controller: {node.core.counts['blocks']} blocks, {node.core.counts['commands']} commands, "
        f"rejected {dict(node.rejected)}"
    )


@app.command("valve")
def node_valve(
    listen: ListenOption = None,
    connect: ConnectOption = None,
    tractor: Annotated[Optional[str], typer.Option(help="Tractor id in the key expressions.")] = None,
    config: ConfigOption = None,
    handed_back: Annotated[
        bool, typer.Option("--handed-back", help="Start with the linkage handed back (a restart mid-session).")
    ] = False,
    ready_file: ReadyOption = None,
) -> None:
    """The valve side of the simulated tractor: tlog's valve commands to its
    linkage valve (on tlogsim/<tractor>/drive), with the watchdog that hands
    the linkage back to the tractor's hitch control when the commands stop
    ([valve] watchdog_ms) and takes them again once the controller is back
    and the operator re-enables it."""
    import schemas
    from logger.runtime.session import tractor_id
    from logger.runtime.valve import ValveNode, describe
    from schemas import pb

    cfg = load_config(config)
    t = tractor or tractor_id(cfg)
    stop = threading.Event()
    _serve(stop)
    session = _bus(listen, connect)
    wire = session.declare_publisher(_drive_key(t))

    def apply(volts: float, active: bool) -> None:
        wire.put(schemas.encode(pb.ValveCommand(tractor=t, command_v=volts, active=active)))

    def handback() -> None:
        wire.put(schemas.encode(pb.ValveCommand(tractor=t, command_v=float("nan"), active=False)))

    node = ValveNode(session, t, apply, handback, cfg.valve.watchdog_ms, engaged=not handed_back)
    _ready(ready_file)
    try:
        while not stop.wait(0.2):
            pass
    finally:
        node.close()
        with contextlib.suppress(Exception):
            wire.undeclare()
        session.close()
    typer.echo(describe(node))


def _drive_key(tractor: str) -> str:
    """The simulated linkage valve's input: outside tlog/<t>/** (the wire, not a message to record)."""
    return f"tlogsim/{tractor}/drive"


@app.command("sensors")
def node_sensors(
    listen: ListenOption = None,
    connect: ConnectOption = None,
    tractor: Annotated[Optional[str], typer.Option(help="Tractor id in the key expressions.")] = None,
    config: ConfigOption = None,
    mode: ModeOption = None,
    set_depth: DepthOption = None,
    source: Annotated[
        Optional[list[str]], typer.Option(help="The source (sim, board, nmea, can; default sim), repeatable.")
    ] = None,
    source_option: Annotated[
        Optional[list[str]], typer.Option("--source-option", help="SOURCE.KEY=VALUE for a source.")
    ] = None,
    seed: Annotated[int, typer.Option(help="Simulated tractor: seed.")] = 1,
    speed: Annotated[float, typer.Option(help="Simulated tractor: simulated time per wall-clock time.")] = 1.0,
    passes: Annotated[int, typer.Option(help="Simulated tractor: passes in the field.")] = 12,
    length: Annotated[float, typer.Option(help="Simulated tractor: pass length, m.")] = 200.0,
    hitch: Annotated[str, typer.Option(help="Simulated tractor: tlog, position, draught or mixed.")] = "tlog",
    fault: Annotated[Optional[list[str]], typer.Option(help="Simulated tractor: inject KIND@START+DURATION.")] = None,
    stop_at: StopOption = None,
    lift: LiftOption = None,
    duration: Annotated[Optional[float], typer.Option(help="Simulated seconds of the session to run.")] = None,
    session_mono0: Mono0Option = None,
    ready_file: ReadyOption = None,
) -> None:
    """A sensor node: a source and a publisher per chain it delivers. The
    simulated tractor (the default) takes its valve's drive on
    tlogsim/<tractor>/drive; restarted mid-session (--session-mono0) it
    starts its field again, its sample times going on from the session's."""
    from logger.cli.record import _source_options
    from logger.runtime.clock import WallClock
    from logger.runtime.nodes import SensorNode
    from logger.runtime.session import open_sources, tractor_id
    from logger.runtime.sources.sim import SimSource

    cfg = with_control(load_config(config), mode, set_depth)
    t = tractor or tractor_id(cfg)
    names = source or ["sim"]
    stop = threading.Event()
    _serve(stop)
    if names == ["sim"]:
        if speed <= 0:
            raise typer.BadParameter("a supervised simulated tractor needs --speed above 0", param_hint="--speed")
        t0 = 0 if session_mono0 is None else max(0, int((time.monotonic_ns() - session_mono0) * speed))
        sim = SimSource(cfg, sim_spec(cfg, seed, passes, length, hitch, fault, stop_at, lift), speed, WallClock(), t0)
        if duration is not None:
            sim.duration_ns = max(0, int(duration * 1e9) - t0)
        sources: list[Any] = [sim]
    else:
        sim = None
        sources = open_sources(cfg, names, _source_options(source_option or []))
    session = _bus(listen, connect)
    nodes = [SensorNode(session, s, cfg, t) for s in sources]
    wire = watch = None
    if sim is not None:
        # on the wall clock: a simulator running behind its pace must not take the lag for a dead valve node
        wire, watch = _drive_wire(session, t, sim, cfg.valve.watchdog_ms, WallClock())
    for n in nodes:
        n.start()
    _ready(ready_file)
    error = None
    try:
        while not stop.wait(0.1):
            if all(n.finished.is_set() for n in nodes):
                break
    finally:
        if watch is not None:
            watch.set()
        for n in nodes:
            n.close()
            error = error or n.error
        if wire is not None:
            with contextlib.suppress(Exception):
                wire.undeclare()
        for s in sources:
            s.close()
        session.close()
    typer.echo(f"sensors: {', '.join(f'{c} {p.messages}' for n in nodes for c, p in n.publishers.items())}")
    if error is not None:
        typer.echo(f"tlog node sensors: {error!r}", err=True)
        raise typer.Exit(EXIT_FAILED)


def _drive_wire(session: Any, tractor: str, sim: Any, watchdog_ms: float, clock: Any) -> tuple[Any, threading.Event]:
    """The simulated linkage valve's input from a valve node of its own; the
    tractor's own safeguard: no drive for the watchdog's time (the valve node
    died) hands the linkage back to the tractor's hitch control."""
    import schemas
    from schemas import pb

    state = {"last": None, "driven": False}
    lock = threading.Lock()

    def on_drive(sample: Any) -> None:
        try:
            cmd = schemas.decode(pb.ValveCommand, sample.payload.to_bytes())
        except schemas.DecodeError:
            return
        with lock:
            state["last"], state["driven"] = clock.now_ns(), bool(cmd.active)
        sim.valve_command(cmd.command_v, cmd.active)

    sub = session.declare_subscriber(_drive_key(tractor), on_drive)
    done = threading.Event()

    def watch() -> None:
        limit = int(watchdog_ms * 1e6)
        while not done.wait(max(0.002, watchdog_ms / 4000.0)):
            with lock:
                last, driven = state["last"], state["driven"]
                if driven and last is not None and clock.now_ns() - last > limit:
                    state["driven"] = False
                else:
                    continue
            sim.hand_back()

    threading.Thread(target=watch, name="tlog-sim-drive-watch", daemon=True).start()
    return sub, done


@app.command("recorder")
def node_recorder(
    out: Annotated[Path, typer.Option(help="Folder for the recording's files.")] = Path("recordings"),
    tractor: Annotated[str, typer.Option(help="Tractor id in the key expressions.")] = "mf8480",
    config: Annotated[Optional[Path], typer.Option(help="Tractor configuration to attach.")] = None,
    mode: ModeOption = None,
    set_depth: DepthOption = None,
    listen: ListenOption = None,
    connect: ConnectOption = None,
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
    sim_speed: Annotated[
        Optional[float],
        typer.Option(help="Receipt times on simulated time run this fast (the simulated tractor's), not UTC."),
    ] = None,
    session_mono0: Mono0Option = None,
    session_id: Annotated[Optional[str], typer.Option(help="Join this recording session (a restart).")] = None,
    source_name: Annotated[str, typer.Option("--source-name", help="The source, into the metadata.")] = "bus",
    meta: Annotated[Optional[list[str]], typer.Option(help="KEY=VALUE into the recording's metadata.")] = None,
    summary_file: Annotated[Optional[Path], typer.Option(help="Append the summary here as a JSON line.")] = None,
) -> None:
    """The recorder alone: records tlog/<tractor>/** from the bus until SIGTERM,
    Ctrl-C or --duration, with receipt times from the UTC wall clock (or the
    simulated tractor's scaled time, --sim-speed)."""
    from logger.runtime.clock import ScaledClock, UtcClock
    from logger.runtime.record import RecordSession
    from processing.simrig import UTC_EPOCH_NS

    cfg = with_control(load_config(config), mode, set_depth)
    opts = record_options(
        out, split_size, split_duration, min_free, flush_interval, fsync, field, operator, db, write_summary, cell_m,
        pass_break,
    )  # fmt: skip
    if session_id:
        opts = dataclasses.replace(opts, session_id=session_id)
    clock: Any = UtcClock() if not sim_speed else ScaledClock(UTC_EPOCH_NS, sim_speed, session_mono0)
    extra = dict(kv.split("=", 1) for kv in meta or [] if "=" in kv)
    stop = threading.Event()
    restore = stop_on_signals(stop)
    from logger.runtime.supervisor import watch_parent

    watch_parent(stop.set)
    session = _bus(listen, connect)
    try:
        try:
            rs = RecordSession(session, cfg, tractor, opts, clock, source_name, extra).start()
        except (RuntimeError, OSError) as exc:
            typer.echo(f"tlog node recorder: {exc}", err=True)
            raise typer.Exit(EXIT_FAILED) from None
        _ready(ready_file, str(rs.sink.files[0]) + "\n")
        t_end = time.monotonic() + duration if duration is not None else None
        while not stop.wait(0.1) and not rs.stopped:
            if t_end is not None and time.monotonic() >= t_end:
                break
        summary = rs.stop()
    finally:
        session.close()
        restore()
    if summary_file is not None:
        with open(summary_file, "a") as fh:
            fh.write(json.dumps(dataclasses.asdict(summary), default=str) + "\n")
    console = log_console()
    print_summary(console, summary)
    if summary.stop_reason or summary.error:
        typer.echo(f"tlog node recorder: {summary.stop_reason or summary.error}", err=True)
        raise typer.Exit(EXIT_FAILED)
