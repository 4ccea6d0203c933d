"""``tlog node``: one node of the live loop as a process of its own (the
controller, the recorder, the sources: the simulated tractor or hardware, the
valve side), and the fleet's (the router, the office node). ``tlog record
--processes`` runs the live loop's under its supervisor
(:mod:`logger.runtime.supervisor`); each stops cleanly on SIGTERM (exit 0)
and, supervised, by itself within a moment of the supervisor's death
(:func:`logger.runtime.supervisor.die_with_parent`)."""

from __future__ import annotations

import contextlib
import dataclasses
import json
import signal
import threading
import time
from dataclasses import replace
from pathlib import Path
from typing import Annotated, Any, Optional

import typer

from logger.cli.common import (
    EXIT_FAILED,
    EXIT_USAGE,
    CellMOption,
    ConfigOption,
    ConnectOption,
    FieldVariationOption,
    LiftOption,
    ListenOption,
    PassBreakOption,
    PasswordFileOption,
    RecordDbOption,
    SourceOptionOption,
    StopOption,
    SummaryOption,
    SyncEveryOption,
    TlsRootOption,
    TractorOption,
    UserOption,
    load_config,
    log_console,
    record_options,
    sim_spec,
    start_fleet_agent,
    stop_fleet_agent,
    stop_on_signals,
    tractor_bus_config,
    with_control,
)
from logger.cli.record import print_summary
from storage.recording import SplitPolicy

app = typer.Typer(help="Run one node of the live loop as a process of its own.", no_args_is_help=True)

ReadyOption = Annotated[Optional[Path], typer.Option(help="Write this file once subscribed and publishing.")]
ModeOption = Annotated[Optional[str], typer.Option(help="Work mode at the start: work-rate, fuel or depth.")]
DepthOption = Annotated[Optional[float], typer.Option("--set-depth", help="Set depth at the start, mm.")]
Mono0Option = Annotated[
    Optional[int],
    typer.Option(help="The session's start, monotonic ns (simulated time runs from it; a restarted node goes on)."),
]


def _serve(stop: threading.Event) -> None:
    """SIGTERM and Ctrl-C set ``stop``; so does the supervisor's death (then it exits soon regardless)."""
    from logger.runtime.supervisor import die_with_parent

    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    die_with_parent(stop.set)


def _ready(path: Path | None, text: str = "ready\n", settle_s: float = 0.0) -> None:
    """Write the ready file (atomically), after ``settle_s`` for the subscriptions to reach the other nodes."""
    if path is not None:
        time.sleep(settle_s)
        tmp = path.with_suffix(path.suffix + ".tmp")
        tmp.write_text(text)
        tmp.replace(path)


def _drive_key(tractor: str) -> str:
    """The simulated linkage valve's input: outside tlog/<t>/** (the wire, not a message to record)."""
    return f"tlogsim/{tractor}/drive"


@app.command("controller")
def node_controller(
    listen: ListenOption = None,
    connect: ConnectOption = None,
    tractor: TractorOption = None,
    config: ConfigOption = None,
    mode: ModeOption = None,
    set_depth: DepthOption = None,
    ready_file: ReadyOption = None,
    user: UserOption = None,
    password_file: PasswordFileOption = None,
    tls_root_ca: TlsRootOption = None,
    db: Annotated[
        Optional[str],
        typer.Option("--db", help="Summary database (the recorder's): slip starts from the tractor's latest "
                                  "rolling-radius calibration in it (without: the configured radius)."),
    ] = None,
) -> None:
    """The linkage controller alone: subscribes to the chains, publishes valve
    commands, derived state and events, until SIGTERM or Ctrl-C."""
    from logger.agronomy.feed import start_compliance, start_radius
    from logger.runtime.bus import open_session
    from logger.runtime.heap import IdleCollector, freeze_startup_heap
    from logger.runtime.nodes import ControllerNode
    from logger.runtime.session import tractor_id

    cfg = with_control(load_config(config), mode, set_depth)
    name = tractor or tractor_id(cfg)
    # only read: the recorder makes and upgrades the database
    cfg, radius = start_radius(cfg, db, name, migrate=False)
    cfg, compliance = start_compliance(cfg, db, name, migrate=False)
    typer.echo(f"controller: slip uses {radius.describe()}; depth uses {compliance.describe()}")
    bc = tractor_bus_config(name, listen, connect, user, password_file, tls_root_ca)
    stop = threading.Event()
    _serve(stop)
    session = open_session(bc)
    node = ControllerNode(session, cfg, name)
    freeze_startup_heap()
    node.after_sample = IdleCollector()  # a process of its own: the collector between samples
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
    tractor: TractorOption = None,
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
    from logger.runtime.bus import open_session
    from logger.runtime.session import tractor_id
    from logger.runtime.valve import ValveNode, describe
    from schemas import pb

    cfg = load_config(config)
    t = tractor or tractor_id(cfg)
    stop = threading.Event()
    _serve(stop)
    session = open_session(tractor_bus_config(t, listen, connect, None, None, None))
    wire = session.declare_publisher(_drive_key(t))

    def apply(volts: float, active: bool, t_ns: int) -> None:
        wire.put(schemas.encode(pb.ValveCommand(tractor=t, t_ns=t_ns, command_v=volts, active=active)))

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


@app.command("hitch")
def node_hitch(
    hitch_map: Annotated[
        Optional[Path],
        typer.Option("--hitch-map", help="The fitted map (`tlog can hitch-map`; default [isobus] hitch_map)."),
    ] = None,
    interface: Annotated[
        Optional[str], typer.Option(help="python-can interface of the implement bus (default [isobus] interface).")
    ] = None,
    channel: Annotated[
        Optional[str], typer.Option(help="python-can channel of the implement bus (default [isobus] channel).")
    ] = None,
    address: Annotated[
        Optional[int], typer.Option(help="Preferred source address, 128-247 when self-configurable ([isobus]).")
    ] = None,
    identity: Annotated[
        Optional[int], typer.Option(help="The NAME's identity number, unique per unit, 21 bits ([isobus]).")
    ] = None,
    handed_back: Annotated[
        bool, typer.Option("--handed-back", help="Start with the hitch handed back (a restart mid-session).")
    ] = False,
    listen: ListenOption = None,
    connect: ConnectOption = None,
    tractor: TractorOption = None,
    config: ConfigOption = None,
    ready_file: ReadyOption = None,
    user: UserOption = None,
    password_file: PasswordFileOption = None,
    tls_root_ca: TlsRootOption = None,
) -> None:
    """The valve side on a stock tractor's implement bus: tlog's valve commands
    as the rear hitch position command (65090, every 100 ms) where the tractor
    offers it (65033), after claiming an address (ISO 11783-5); the operator's
    lever, a NACK, the tractor's status or tlog's commands stopping hand the
    hitch back with an event. Exits 1, saying why, where the tractor does not
    offer the command: the hitch stays on the voltage valve. Its bus, map and
    NAME come from the configuration's [isobus] table unless given here;
    `tlog record` starts it itself where [isobus] hitch_command is true."""
    import can

    from logger.runtime.bus import open_session
    from logger.runtime.isobus import Name, open_hitch_node
    from logger.runtime.session import tractor_id
    from logger.runtime.valve import describe
    from processing.hitchmap import HitchMap

    cfg = load_config(config)
    iso = cfg.isobus
    t = tractor or tractor_id(cfg)
    map_path = hitch_map if hitch_map is not None else hitch_map_path(cfg, config)
    if map_path is None:
        typer.echo("tlog node hitch: no --hitch-map and no [isobus] hitch_map in the configuration", err=True)
        raise typer.Exit(EXIT_USAGE)
    try:
        hm = HitchMap.from_plain(json.loads(map_path.read_text(encoding="utf-8")))
    except (OSError, ValueError, KeyError, AssertionError) as exc:
        typer.echo(f"--hitch-map {map_path}: {exc}", err=True)
        raise typer.Exit(EXIT_USAGE) from None
    interface = interface or iso.interface
    channel = channel or iso.channel
    try:
        bus = can.Bus(interface=interface, channel=channel)
    except (can.CanError, OSError, ValueError, ImportError) as exc:
        typer.echo(f"CAN interface {interface!r} channel {channel!r} cannot be opened: {exc}", err=True)
        raise typer.Exit(EXIT_FAILED) from None
    stop = threading.Event()
    _serve(stop)
    session = open_session(tractor_bus_config(t, listen, connect, user, password_file, tls_root_ca))
    name = Name(identity=identity if identity is not None else iso.identity)
    try:
        cmd, node = open_hitch_node(session, cfg, t, bus, hm.pct_for_alpha, name,
                                    address if address is not None else iso.address,
                                    engaged=not handed_back)  # fmt: skip
    except RuntimeError as exc:
        typer.echo(f"tlog node hitch: {exc}", err=True)
        bus.shutdown()
        session.close()
        raise typer.Exit(EXIT_FAILED) from None
    _ready(ready_file)
    try:
        while not stop.wait(0.2):
            pass
    finally:
        node.close()
        cmd.close()
        bus.shutdown()
        session.close()
    typer.echo(
        f"{describe(node)}; 65090: {cmd.sent} sent at address {cmd.claim.address}, "
        f"{cmd.guard.handbacks} hand-back(s); the sender {cmd.scheduling}"
    )


def hitch_map_path(cfg: Any, config: Path | None) -> Path | None:
    """[isobus] hitch_map as a path: relative to the configuration file's folder."""
    text = cfg.isobus.hitch_map
    if not text:
        return None
    p = Path(text).expanduser()
    if not p.is_absolute() and config is not None:
        p = config.parent / p
    return p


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
        sim.valve_command(cmd.command_v, cmd.active, cmd.t_ns or None)  # a hand-back carries no sample time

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
    user: UserOption = None,
    password_file: PasswordFileOption = None,
    tls_root_ca: TlsRootOption = None,
    sync_every: SyncEveryOption = 60.0,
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
    simulated tractor's scaled time, --sim-speed). With --user and
    --password-file, the fleet agent beside it and `tlog sync` to the office
    every --sync-every seconds and whenever the link comes back."""
    from fieldsim.rig import UTC_EPOCH_NS
    from logger.runtime.bus import open_session
    from logger.runtime.clock import ScaledClock, UtcClock
    from logger.runtime.record import RecordSession
    from logger.runtime.supervisor import die_with_parent

    cfg = with_control(load_config(config), mode, set_depth)
    opts = record_options(
        out, split_size, split_duration, min_free, flush_interval, fsync, field, operator, db, write_summary, cell_m,
        pass_break,
    )  # fmt: skip
    if session_id:
        opts = dataclasses.replace(opts, session_id=session_id)
    from logger.agronomy.feed import start_compliance, start_radius

    # the starts the controller node takes from the same database (`tlog node controller --db`)
    cfg, radius = start_radius(cfg, opts.db, tractor)
    cfg, compliance = start_compliance(cfg, opts.db, tractor)
    clock: Any = UtcClock() if not sim_speed else ScaledClock(UTC_EPOCH_NS, sim_speed, session_mono0)
    extra = {
        "rolling_radius": radius.text(),
        "tine_compliance": compliance.text(),
        **dict(kv.split("=", 1) for kv in meta or [] if "=" in kv),
    }
    bc = tractor_bus_config(tractor, listen, connect, user, password_file, tls_root_ca)
    stop = threading.Event()
    restore = stop_on_signals(stop)
    die_with_parent(stop.set)
    session = open_session(bc)
    agent = None
    console = log_console()
    try:
        try:
            rs = RecordSession(session, cfg, tractor, opts, clock, source_name, extra)
            agent = start_fleet_agent(session, tractor, rs, user, sync_every)
            rs.start()
        except (RuntimeError, OSError) as exc:
            typer.echo(f"tlog node recorder: {exc}", err=True)
            raise typer.Exit(EXIT_FAILED) from None
        # supervised: a moment for the subscription to reach the others, so the restart's event is recorded
        _ready(ready_file, str(rs.sink.files[0]) + "\n", 0.3 if session_id else 0.0)
        t_end = time.monotonic() + duration if duration is not None else None
        while not stop.wait(0.1) and not rs.stopped:
            if t_end is not None and time.monotonic() >= t_end:
                break
        summary = rs.stop()
        stop_fleet_agent(agent, console)
    finally:
        session.close()
        restore()
    if summary_file is not None:
        with open(summary_file, "a") as fh:
            fh.write(json.dumps(dataclasses.asdict(summary), default=str) + "\n")
    print_summary(console, summary)
    if summary.stop_reason or summary.error:
        typer.echo(f"tlog node recorder: {summary.stop_reason or summary.error}", err=True)
        raise typer.Exit(EXIT_FAILED)


@app.command("sources")
def node_sources(
    source: Annotated[
        Optional[list[str]],
        typer.Option(help="Where the samples come from, repeatable (sim, board, nmea, can; default: [inputs])."),
    ] = None,
    source_option: SourceOptionOption = None,
    config: ConfigOption = None,
    mode: ModeOption = None,
    set_depth: DepthOption = None,
    tractor: TractorOption = None,
    listen: ListenOption = None,
    connect: ConnectOption = None,
    user: UserOption = None,
    password_file: PasswordFileOption = None,
    tls_root_ca: TlsRootOption = None,
    seed: Annotated[int, typer.Option(help="Simulated tractor: seed.")] = 1,
    speed: Annotated[float, typer.Option(help="Simulated tractor: simulated time per wall-clock time.")] = 1.0,
    passes: Annotated[int, typer.Option(help="Simulated tractor: passes in the field.")] = 12,
    length: Annotated[float, typer.Option(help="Simulated tractor: pass length, m.")] = 200.0,
    hitch: Annotated[str, typer.Option(help="Simulated tractor: tlog, position, draught or mixed.")] = "tlog",
    fault: Annotated[Optional[list[str]], typer.Option(help="Simulated tractor: inject KIND@START+DURATION.")] = None,
    stop_at: StopOption = None,
    lift: LiftOption = None,
    field_variation: FieldVariationOption = "moderate",
    duration: Annotated[Optional[float], typer.Option(help="Simulated tractor: seconds of the session to run.")] = None,
    session_mono0: Mono0Option = None,
    ready_file: ReadyOption = None,
) -> None:
    """The sources alone: every chain calibrated, checked and published, without
    the controller or the recorder, until SIGTERM or Ctrl-C (the appliance's
    tlog-sources unit). Hardware sources apply valve commands where they take
    them; the simulated tractor (--source sim, a node of `tlog record
    --processes`) takes its valve's drive on tlogsim/<tractor>/drive from
    `tlog node valve`, and restarted mid-session (--session-mono0) starts its
    field again, its sample times going on from the session's."""
    from logger.cli.record import _source_options
    from logger.runtime.bus import open_session
    from logger.runtime.clock import WallClock
    from logger.runtime.nodes import SensorNode
    from logger.runtime.session import LiveSession, open_sources, tractor_id
    from logger.runtime.sources.sim import SimSource

    cfg = with_control(load_config(config), mode, set_depth)
    names = source or list(cfg.inputs)
    if not names or ("sim" in names and names != ["sim"]):
        typer.echo("tlog node sources: name the sources (--source, or [inputs] tables); "
                   "the simulated tractor (--source sim) on its own", err=True)  # fmt: skip
        raise typer.Exit(2)
    name = tractor or tractor_id(cfg)
    bc = tractor_bus_config(name, listen, connect, user, password_file, tls_root_ca)
    stop = threading.Event()
    _serve(stop)
    if names != ["sim"]:
        sources = open_sources(cfg, names, _source_options(source_option or []))
        with LiveSession(cfg, sources, bus_config=bc, tractor=name, controller=False) as live:
            live.start()
            _ready(ready_file)
            while not stop.wait(0.2) and not live.finished():
                pass
            live.stop_sources()
            error = live.error
        if error is not None:
            typer.echo(f"tlog node sources: {error!r}", err=True)
            raise typer.Exit(EXIT_FAILED)
        return
    if speed <= 0:
        raise typer.BadParameter("the simulated tractor on its own needs --speed above 0", param_hint="--speed")
    t0 = 0 if session_mono0 is None else max(0, int((time.monotonic_ns() - session_mono0) * speed))
    spec = sim_spec(cfg, seed, passes, length, hitch, fault, stop_at, lift, field_variation)
    if t0:
        # restarted mid-session: --fault times are the session's, so the faults already past do not come again
        spec = replace(spec, faults=_faults_after(spec.faults, t0 / 1e9))
    sim = SimSource(cfg, spec, speed, WallClock(), t0)
    if duration is not None:
        sim.duration_ns = max(0, int(duration * 1e9) - t0)
    session = open_session(bc)
    node = SensorNode(session, sim, cfg, name)
    # on the wall clock: a simulator running behind its pace must not take the lag for a dead valve node
    wire, watch = _drive_wire(session, name, sim, cfg.valve.watchdog_ms, WallClock())
    node.start()
    _ready(ready_file)
    try:
        while not stop.wait(0.1) and not node.finished.is_set():
            pass
    finally:
        watch.set()
        node.close()
        with contextlib.suppress(Exception):
            wire.undeclare()
        sim.close()
        session.close()
    typer.echo(f"sources: {', '.join(f'{c} {p.messages}' for c, p in node.publishers.items())}")
    if node.error is not None:
        typer.echo(f"tlog node sources: {node.error!r}", err=True)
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
    or with --tractor a tractor appliance's own (see docs/operations/fleet-setup.md)."""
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


def _faults_after(faults: tuple[Any, ...], t0_s: float) -> tuple[Any, ...]:
    """Injected faults in the time of a simulator started ``t0_s`` into the
    session: shifted back by it, the part already past cut off."""
    from fieldsim import Fault

    out = []
    for f in faults:
        start, end = f.start_s - t0_s, f.start_s + f.duration_s - t0_s
        if end > 0:
            out.append(Fault(f.kind, max(start, 0.0), end - max(start, 0.0)))
    return tuple(out)
