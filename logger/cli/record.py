"""``tlog record``: the simulated tractor or the hardware sources, the
controller and the recorder, with the operator display or log lines."""

from __future__ import annotations

import contextlib
import math
import re
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, Any, Optional

import typer
from rich.console import Console
from rich.table import Table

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
    SoilChangeOption,
    SourceOptionOption,
    StartUtcOption,
    StopOption,
    SummaryOption,
    SyncEveryOption,
    TlsRootOption,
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
from logger.cli.info import print_info

app = typer.Typer()


@app.command("record")
def record(
    out: Annotated[Path, typer.Option(help="Folder for the recording's files.")] = Path("recordings"),
    source: Annotated[
        Optional[list[str]],
        typer.Option(help="Where the samples come from, repeatable (sim, board, nmea, can; `tlog sources`)."),
    ] = None,
    source_option: SourceOptionOption = None,
    config: ConfigOption = None,
    duration: Annotated[
        Optional[float], typer.Option(help="Seconds to record (recording time; default: until stopped).")
    ] = None,
    split_size: Annotated[Optional[str], typer.Option(help="Start a new file after this size (e.g. 500MB).")] = None,
    split_duration: Annotated[Optional[str], typer.Option(help="Start a new file after this long (e.g. 10m).")] = None,
    min_free: Annotated[str, typer.Option(help="Stop, file finished, below this free space.")] = "1GiB",
    field: Annotated[str, typer.Option(help="Field name, into the file's metadata.")] = "",
    operator: Annotated[str, typer.Option(help="Operator, into the file's metadata.")] = "",
    no_display: Annotated[bool, typer.Option("--no-display", help="Plain log lines (for a service).")] = False,
    log_every: Annotated[float, typer.Option(help="Seconds between log lines without the display.")] = 10.0,
    seed: Annotated[int, typer.Option(help="Simulated tractor: seed.")] = 1,
    speed: Annotated[float, typer.Option(help="Simulated tractor: simulated time per wall-clock time.")] = 1.0,
    passes: Annotated[int, typer.Option(help="Simulated tractor: passes in the field.")] = 12,
    length: Annotated[float, typer.Option(help="Simulated tractor: pass length, m.")] = 200.0,
    hitch: Annotated[
        str,
        typer.Option(help="Simulated tractor: who drives the hitch: tlog (its valve), position, draught, mixed."),
    ] = "tlog",
    mode: Annotated[Optional[str], typer.Option(help="Work mode at the start: work-rate, fuel or depth.")] = None,
    set_depth: Annotated[Optional[float], typer.Option("--set-depth", help="Set depth at the start, mm.")] = None,
    fault: Annotated[Optional[list[str]], typer.Option(help="Simulated tractor: inject KIND@START+DURATION.")] = None,
    flush_interval: Annotated[float, typer.Option(help="Seconds a message may wait in memory.")] = 0.5,
    fsync: Annotated[bool, typer.Option(help="fdatasync the file every flush interval (power cuts).")] = True,
    listen: ListenOption = None,
    connect: ConnectOption = None,
    info: Annotated[bool, typer.Option(help="Print `tlog info` of the files at the end.")] = True,
    in_process: Annotated[
        bool,
        typer.Option(
            "--in-process", help="Simulated tractor: every node in this process (threads) instead of its own."
        ),
    ] = False,
    db: RecordDbOption = None,
    write_summary: SummaryOption = True,
    cell_m: CellMOption = 5.0,
    tractor: Annotated[
        Optional[str], typer.Option(help="Tractor id: the key prefix tlog/ID/ (default: from the configuration).")
    ] = None,
    user: UserOption = None,
    password_file: PasswordFileOption = None,
    tls_root_ca: TlsRootOption = None,
    sync_every: SyncEveryOption = 60.0,
    pass_break: PassBreakOption = 30.0,
    stop_at: StopOption = None,
    lift: LiftOption = None,
    field_variation: FieldVariationOption = "moderate",
    start_utc: StartUtcOption = None,
    soil_change: SoilChangeOption = None,
    tractor_bus: Annotated[
        Optional[str],
        typer.Option(
            "--tractor-bus",
            help="Simulated tractor: its own ECU on an implement bus (isobus): 65093/65096/65097 recorded, "
            "tlog's hitch command sent as 65090 where the tractor offers it (in this process).",
        ),
    ] = None,
    profile: Annotated[
        Optional[str],
        typer.Option(
            "--profile",
            help="Tractor profile ([tractor] profile): retrofit (the study's sensors) or isobus (the tractor's own "
            "65093/65096/65097 alone, with --tractor-bus isobus; the hitch map from the simulated calibration drive).",
        ),
    ] = None,
    sim_depth_check: Annotated[
        int,
        typer.Option(
            "--sim-depth-check",
            help="Simulated tractor: a simulated depth check of N probe readings on each of the first "
            "--sim-depth-check-passes passes (the simulator's depth, with --sim-probe-error-mm), written as "
            "OUT/depth-check.csv for `tlog can depth-check`.",
        ),
    ] = 0,
    sim_depth_check_passes: Annotated[
        int, typer.Option(help="Simulated depth check: on this many of the first passes.")
    ] = 1,
    sim_probe_error_mm: Annotated[
        float, typer.Option(help="Simulated depth check: the probe's error, uniform within +- this, mm.")
    ] = 10.0,
    processes: Annotated[
        bool,
        typer.Option(
            "--processes",
            help="Each node (recorder, controller, valve, sensors) a process of its own, restarted when it dies.",
        ),
    ] = False,
) -> None:
    """Record every sample into MCAP with the operator display. The sources are
    --source, else those the configuration has [inputs.NAME] tables for; with no
    hardware configured, the simulated tractor: its sensor node and the
    controller each in a process of their own, the recorder here (--in-process:
    all of them threads of this process; --processes: every node a `tlog node`
    process under a supervisor that restarts one that dies). Stops cleanly on Ctrl-C, SIGTERM,
    q or --duration.
    With --connect to the office's router, --user and --password-file the tractor
    joins the fleet: its stream goes up live, and `tlog sync` runs every --sync-every
    seconds; the recording here goes on whatever the link does."""
    from logger.runtime.clock import FollowClock
    from logger.runtime.procs import SimProcesses
    from logger.runtime.record import RecordSession
    from logger.runtime.session import LiveSim, tractor_id

    cfg = with_profile(with_control(load_config(config), mode, set_depth), profile)
    tractor_name = tractor or tractor_id(cfg)
    bc = tractor_bus_config(tractor_name, listen, connect, user, password_file, tls_root_ca)
    # the sources: --source, else those the configuration has [inputs] for, else the simulated tractor
    names = source or list(cfg.inputs) or ["sim"]
    if names != ["sim"] and "sim" in names:
        typer.echo("the simulated tractor delivers every chain: it cannot be mixed with other sources", err=True)
        raise typer.Exit(EXIT_USAGE)
    spec = sim_spec(cfg, seed, passes, length, hitch, fault, stop_at, lift, field_variation, start_utc, soil_change)
    if processes and (start_utc or soil_change):
        raise typer.BadParameter("--processes runs the simulated tractor from its own options: record a second "
                                 "season without it", param_hint="--start-utc")  # fmt: skip
    if tractor_bus is not None and tractor_bus != "isobus":
        raise typer.BadParameter(f"--tractor-bus {tractor_bus!r}: the simulated tractor offers isobus")
    if cfg.tractor.profile == "isobus" and (tractor_bus != "isobus" if names == ["sim"] else "can" not in names):
        raise typer.BadParameter(
            "the isobus profile runs on the tractor's own messages: --source sim --tractor-bus isobus, "
            "or on a tractor --source can (and nmea) with [tractor] profile = \"isobus\" and its hitch map",
            param_hint="--profile",
        )
    if sim_depth_check and (processes or names != ["sim"] or sim_depth_check < 2):
        raise typer.BadParameter("the simulated tractor in this process (no --processes), 2 readings or more",
                                 param_hint="--sim-depth-check")  # fmt: skip
    if tractor_bus is not None and (processes or names != ["sim"]):
        raise typer.BadParameter("--tractor-bus: the simulated tractor in this process (no --processes)")
    if processes:
        from logger.cli.supervised import SupervisedRun, record_processes

        if names == ["sim"] and speed <= 0:
            raise typer.BadParameter("--processes: the simulated tractor at a --speed above 0", param_hint="--speed")
        if user or password_file:
            raise typer.BadParameter("--processes does not join a fleet yet: record without it", param_hint="--user")
        run = SupervisedRun(
            config, mode, set_depth, out,
            {"split_size": split_size, "split_duration": split_duration, "min_free": min_free,
             "flush_interval": flush_interval, "field": field or None, "operator": operator or None, "db": db,
             "cell_m": cell_m, "pass_break": pass_break},
            fsync, write_summary, list(listen or ()), list(connect or ()), names, list(source_option or ()),
            {"seed": seed, "passes": passes, "length": length, "hitch": hitch, "fault": fault, "stop": stop_at,
             "lift": lift, "field_variation": field_variation},
            speed, duration, tractor_name, hitch=names != ["sim"] and cfg.isobus.hitch_command,
        )  # fmt: skip
        record_processes(run, cfg, no_display, log_every, info, _watch, print_summary)
        return
    opts = record_options(
        out, split_size, split_duration, min_free, flush_interval, fsync, field, operator, db, write_summary, cell_m,
        pass_break,
    )  # fmt: skip
    from logger.agronomy.feed import start_compliance, start_radius

    # the tractor's latest stored rolling-radius calibration, where the database holds one: slip starts from it
    cfg, radius = start_radius(cfg, opts.db, tractor_name)
    # and the depth estimator from the compliance a depth wheel last taught for this tractor and implement
    cfg, compliance = start_compliance(cfg, opts.db, tractor_name)
    if names != ["sim"]:
        _record_hardware(
            cfg,
            names,
            _source_options(source_option or []),
            opts,
            duration,
            no_display,
            log_every,
            bc,
            info,
            tractor_name,
            (user, sync_every),
            config,
            {"tine_compliance": compliance.text()},
        )
        return
    stop = threading.Event()
    restore = stop_on_signals(stop)
    console = log_console()
    err = log_console(stderr=True)
    # the fleet's bus (credentials, a client of the appliance's router) keeps every node on this session
    one_process = (
        in_process or user is not None or bc.mode != "peer" or bool(bc.extra) or tractor_bus is not None
        or sim_depth_check > 0
    )  # fmt: skip
    live_cm: Any = (
        LiveSim(cfg, spec, speed=speed, bus_config=bc, tractor=tractor_name, tractor_bus=tractor_bus)
        if one_process
        else SimProcesses(cfg, spec, tractor_name, speed=speed, duration_s=duration, bus_config=bc)
    )
    sensor_error: Any = None
    pace: Pace | None = None
    try:
        with live_cm as live:
            clock = FollowClock(spec.start_utc_ns, lambda: live.sim_t_ns)
            try:
                rs = RecordSession(
                    live.sessions[0],
                    live.config,  # the isobus profile's: with the hitch map of the simulated calibration drive
                    live.tractor,
                    opts,
                    clock,
                    "sim",
                    {
                        "sim_seed": str(seed),
                        "sim_speed": f"{speed:g}",
                        "sim_field": f"{passes} x {length:g} m",
                        "sim_hitch": hitch,
                        **_isobus_metadata(live),
                        "rolling_radius": radius.text(),
                        "tine_compliance": compliance.text(),
                    },
                )
            except (RuntimeError, OSError) as exc:
                err.print(f"tlog record: {exc}")
                raise typer.Exit(EXIT_FAILED) from None
            agent = start_fleet_agent(live.sessions[0], live.tractor, rs, user, sync_every)
            rs.start()
            if duration is not None and one_process:
                live.source.duration_ns = int(duration * 1e9)
            if sim_depth_check:
                from fieldsim.depthprobe import DepthProbe

                live.source.probe = DepthProbe(
                    length, sim_depth_check, sim_probe_error_mm, seed, tuple(range(max(sim_depth_check_passes, 1)))
                )
            live.start()
            display = not no_display and console.is_terminal
            pace = Pace(speed, lambda: live.sim_t_ns, lambda: live.fell_behind)
            _watch(live, rs, stop, console, display, log_every, live.finished, pace)
            pace.tick()
            live.stop_sources()
            time.sleep(0.05)  # the controller's last outputs
            summary = rs.stop()
            stop_fleet_agent(agent, console)
            if sim_depth_check:
                _write_depth_check(out, live.source.probe, console)
            sensor_error = live.error or None
    except RuntimeError as exc:  # a node that did not start
        err.print(f"tlog record: {exc}")
        raise typer.Exit(EXIT_FAILED) from None
    finally:
        restore()
    print_summary(console, summary)
    held = pace.overall() if pace is not None else ""
    if held:
        console.print(held, highlight=False)
    if info:
        for f in summary.files:
            print_info(console, f)
    if summary.error or sensor_error:
        why = summary.error or (sensor_error if isinstance(sensor_error, str) else repr(sensor_error))
        err.print(f"tlog record: {why}")
        raise typer.Exit(EXIT_FAILED)
    if summary.stop_reason:
        err.print(f"tlog record: {summary.stop_reason}")
        raise typer.Exit(EXIT_FAILED)


def _write_depth_check(out: Path, probe: Any, console: Any) -> None:
    """The simulated depth check's readings as ``OUT/depth-check.csv``; says how many were taken."""
    path = out / "depth-check.csv"
    path.write_text(probe.csv_text(), encoding="utf-8")
    short = f" (of {probe.expected}: the run ended before the rest)" if len(probe.readings) < probe.expected else ""
    console.print(f"simulated depth check: {len(probe.readings)} readings{short} -> {path}", highlight=False)


def with_profile(cfg: Any, profile: str | None) -> Any:
    """The configuration with ``[tractor] profile`` from ``--profile`` (None: as configured)."""
    import dataclasses

    if profile is None:
        return cfg
    if profile not in ("retrofit", "isobus"):
        raise typer.BadParameter(f"{profile!r}: retrofit or isobus", param_hint="--profile")
    return dataclasses.replace(cfg, tractor=dataclasses.replace(cfg.tractor, profile=profile))


def _isobus_metadata(live: Any) -> dict[str, str]:
    """The tractor bus and the hitch map it commands through, for the file's metadata."""
    import json

    if getattr(live, "tractor_bus", None) is None:
        return {}
    return {"sim_tractor_bus": str(live.tractor_bus), "isobus_hitch_map": json.dumps(live.hitch_map.as_plain())}


class Pace:
    """The simulated tractor's real speed against the one asked for: the factor
    over the last few seconds of wall time, and (once) the words when the
    machine cannot hold it."""

    def __init__(self, asked: float, sim_ns: Callable[[], int], fell_behind: Callable[[], int]) -> None:
        self.asked = asked
        self._sim_ns, self._fell = sim_ns, fell_behind
        self._hist: list[tuple[float, int]] = []
        self.said = False
        #: (wall, simulated ns) when simulated time was first seen under way, and when last seen moving
        self._first: tuple[float, int] | None = None
        self._last: tuple[float, int] | None = None

    def tick(self) -> None:
        """Note where simulated time is now (the watch loop's every turn)."""
        now, sim = time.monotonic(), self._sim_ns()
        if sim <= 0:
            return  # not under way yet (the nodes starting, the go not given)
        if self._first is None:
            self._first = (now, sim)
        if self._last is None or sim != self._last[1]:
            self._last = (now, sim)

    def overall(self) -> str:
        """The session's real speed from the first look at simulated time under
        way to the last time it was seen moving (start-up and the file's finish
        left out; the watch loop looks every 0.1 s, or 0.25 s with the display), for the end."""
        if self._first is None or self._last is None or self._last[0] - self._first[0] < 1.0:
            return ""
        wall = self._last[0] - self._first[0]
        sim_s = (self._last[1] - self._first[1]) / 1e9
        asked = f"of {self.asked:.10g}x" if self.asked else "(--speed 0: as fast as it can)"
        return f"simulated {sim_s:.2f} s in {wall:.2f} s of wall time: {sim_s / wall:.2f}x {asked}"

    def factor(self) -> float:
        """Simulated seconds per wall second over the last 5 s (NaN until there are two readings)."""
        now, sim = time.monotonic(), self._sim_ns()
        self._hist.append((now, sim))
        while len(self._hist) > 2 and now - self._hist[0][0] > 5.0:
            self._hist.pop(0)
        t0, s0 = self._hist[0]
        return (sim - s0) / 1e9 / (now - t0) if now - t0 > 0.5 else math.nan

    def warning(self) -> str:
        """Once, when the simulated tractor fell behind and gave up catching up
        (and its real speed is known): why the factor is lower."""
        if self.said or not self.asked or not self._fell():
            return ""
        f = self.factor()
        if not math.isfinite(f) or time.monotonic() - self._hist[0][0] < 2.0:
            return ""  # a factor over two seconds at least: the start is slower than the run
        self.said = True
        return (
            f"tlog record: this machine cannot hold --speed {self.asked:.10g}: running as fast as it can "
            f"(about {f:.1f}x); the recording is complete, only slower"
        )


def _source_options(items: list[str]) -> dict[str, dict[str, Any]]:
    """SOURCE.KEY=VALUE items -> {source: {key: value}} (numbers as numbers)."""
    out: dict[str, dict[str, Any]] = {}
    for it in items:
        m = re.fullmatch(r"([a-z_]+)\.([a-z_]+)=(.*)", it)
        if not m:
            raise typer.BadParameter(f"--source-option {it!r}: use SOURCE.KEY=VALUE, e.g. can.interface=virtual")
        v: Any = m.group(3)
        with contextlib.suppress(ValueError):
            v = int(v, 0)
        out.setdefault(m.group(1), {})[m.group(2)] = v
    return out


def _record_hardware(
    cfg: Any,
    names: list[str],
    cli_opts: dict[str, dict[str, Any]],
    opts: Any,
    duration: float | None,
    no_display: bool,
    log_every: float,
    bc: Any,
    info: bool,
    tractor: str,
    fleet: tuple[str | None, float],
    config_path: Path | None = None,
    extra: dict[str, str] | None = None,
) -> None:
    """`tlog record` on real inputs: receipt times from the UTC wall clock.
    With [isobus] hitch_command, `tlog node hitch` (the valve side on the
    tractor's implement bus) runs beside it, supervised: restarted handed
    back when it dies, stopped first at the end, never outliving this process."""
    from logger.runtime.clock import UtcClock
    from logger.runtime.record import RecordSession
    from logger.runtime.session import LiveSession, open_sources

    endpoint = ""
    if cfg.isobus.hitch_command:
        if bc.mode != "peer" or bc.extra:
            typer.echo("tlog record: [isobus] hitch_command with the fleet's bus (--user): run `tlog node hitch` "
                       "beside it on the appliance's bus", err=True)  # fmt: skip
            raise typer.Exit(EXIT_USAGE)
        endpoint, bc = _own_endpoint(bc)
    sources = open_sources(cfg, names, cli_opts)  # a SourceError: the app's handler, exit 2
    stop = threading.Event()
    restore = stop_on_signals(stop)
    console = log_console()
    hitch: Any = None
    try:
        with LiveSession(cfg, sources, bus_config=bc, tractor=tractor) as live:
            try:
                rs = RecordSession(live.sessions[0], cfg, tractor, opts, UtcClock(), "+".join(names), extra)
            except (RuntimeError, OSError) as exc:
                typer.echo(f"tlog record: {exc}", err=True)
                raise typer.Exit(EXIT_FAILED) from None
            agent = start_fleet_agent(live.sessions[0], tractor, rs, *fleet)
            rs.start()
            if endpoint:
                hitch = _start_hitch(live.sessions[0], tractor, config_path, endpoint, Path(opts.out_dir), console)
            live.start()
            t_end = time.monotonic() + duration if duration is not None else None

            def finished() -> bool:
                return live.finished() or (t_end is not None and time.monotonic() >= t_end)

            _watch(live, rs, stop, console, not no_display and console.is_terminal, log_every, finished)
            if hitch is not None:
                hitch.stop()  # the valve side first: the sources' end is no dead controller to it
            live.stop_sources()
            time.sleep(0.05)
            summary = rs.stop()
            stop_fleet_agent(agent, console)
            error = live.error
    finally:
        if hitch is not None and not hitch.stopped:
            hitch.stop()
        restore()
    print_summary(console, summary)
    if info:
        for f in summary.files:
            print_info(console, f)
    if summary.error or error is not None or summary.stop_reason:
        typer.echo(f"tlog record: {summary.error or summary.stop_reason or repr(error)}", err=True)
        raise typer.Exit(EXIT_FAILED)


def _own_endpoint(bc: Any) -> tuple[str, Any]:
    """A TCP endpoint this process's session listens on (one of --listen's, else a free loopback port
    added), for a node process to connect to; and the bus configuration with it."""
    import dataclasses
    import socket

    for ep in bc.listen:
        if ep.startswith("tcp/") and not ep.endswith(":0"):
            return str(ep), bc
    with socket.socket() as sk:
        sk.bind(("127.0.0.1", 0))
        ep = f"tcp/127.0.0.1:{sk.getsockname()[1]}"
    return ep, dataclasses.replace(bc, listen=(*bc.listen, ep))


def _start_hitch(session: Any, tractor: str, config: Path | None, endpoint: str, out: Path, console: Any) -> Any:
    """`tlog node hitch` under the supervisor, its deaths and restarts on ``tlog/<t>/event/supervisor``
    (so the recording shows them) and as log lines; its output in ``OUT/nodes/hitch.log``."""
    from logger.cli.supervised import hitch_spec, supervisor_events
    from logger.runtime.clock import UtcClock
    from logger.runtime.supervisor import Supervisor

    rundir = out / "nodes"
    rundir.mkdir(parents=True, exist_ok=True)
    # its publisher lives as long as the session (closed with it)
    on_event, _events = supervisor_events(
        session, tractor, UtcClock(), console, f" (its output: {rundir / 'hitch.log'})"
    )

    sup = Supervisor([hitch_spec(config, endpoint, tractor, rundir)], on_event=on_event,
                     status_file=rundir / "status.json")  # fmt: skip
    sup.start()
    console.print(f"the hitch command: `tlog node hitch` (pid {sup.pid('hitch')}), its output in "
                  f"{rundir / 'hitch.log'}", highlight=False)  # fmt: skip
    return sup


def _health(rs: Any, meter: Any, t0: float, pace: Pace | None = None) -> Any:
    from logger.runtime.display import Health

    tot = rs.recorder.totals()
    w = rs.sink.writer
    return Health(
        speed_x=pace.factor() if pace is not None else math.nan,
        speed_asked=pace.asked if pace is not None else math.nan,
        rates_hz=meter.update(rs.recorder),
        gaps=tot.gaps,
        missing=tot.missing,
        rejected=tot.rejected,
        file_bytes=w.bytes_written if w is not None else 0,
        free_bytes=rs.free_bytes(),
        file_name=Path(w.path).name if w is not None else "",
        elapsed_s=time.monotonic() - t0,
    )


def _print_pass_events(console: Console, recorder: Any, printed: int) -> int:
    """Log lines for the passes the recorder started and ended since ``printed`` events; the new count."""
    from logger.runtime.display import event_line

    n = int(recorder.event_count)
    new = list(recorder.events)[-(n - printed) :] if n > printed else []
    for k, e in new:
        if k.endswith("/event/recorder"):
            console.print(event_line(k, e), highlight=False, soft_wrap=True)
    return n


def _watch(
    live: Any,
    rs: Any,
    stop: threading.Event,
    console: Console,
    display: bool,
    log_every: float,
    finished: Callable[[], bool],
    pace: Pace | None = None,
) -> None:
    """Until the source ends, the recorder stops, or ``stop``: the display or log lines."""
    from logger.runtime.display import KeyReader, RateMeter, key_request, render, status_line
    from logger.runtime.nodes import ControlRequests

    meter = RateMeter()
    t0 = time.monotonic()

    def done() -> bool:
        return stop.is_set() or finished() or rs.stopped

    if not display:
        next_log = t0 + log_every
        printed = 0
        while not done():
            time.sleep(0.1)
            if pace is not None:
                pace.tick()
            printed = _print_pass_events(console, rs.recorder, printed)
            said = pace.warning() if pace is not None else ""
            if said:
                log_console(stderr=True).print(said, highlight=False, soft_wrap=True)
            if time.monotonic() >= next_log:
                console.print(status_line(rs.recorder, _health(rs, meter, t0, pace)), highlight=False)
                next_log += log_every
        return
    from rich.live import Live

    def on_key(k: str) -> None:
        if k in ("q", "Q"):
            stop.set()
            return
        req = key_request(k, rs.recorder)
        if req is not None:
            requests.put(origin="display", **req)

    requests = ControlRequests(live.sessions[0], live.tractor)
    keys = KeyReader(on_key).start() if KeyReader.available() else None
    title = f"tlog record · {live.config.tractor.name} · {live.config.implement.name}"
    try:
        with Live(
            render(rs.recorder, _health(rs, meter, t0, pace), title), console=console, refresh_per_second=4
        ) as lv:
            while not done():
                time.sleep(0.25)
                if pace is not None:
                    pace.tick()
                said = pace.warning() if pace is not None else ""
                if said:
                    lv.console.print(said, highlight=False, soft_wrap=True)
                lv.update(render(rs.recorder, _health(rs, meter, t0, pace), title))
    finally:
        if keys is not None:
            keys.close()
        requests.close()


def print_summary(console: Console, summary: Any) -> None:
    t = Table(title="recorded", title_justify="left")
    t.add_column("key", no_wrap=True, min_width=max((len(k) for k in summary.counts), default=3))
    for col in ("received", "written", "rejected", "gaps", "missing"):
        t.add_column(col, justify="right")
    for k, c in summary.counts.items():
        t.add_row(k, str(c.received), str(c.written), str(c.rejected), str(c.gaps), str(c.missing))
    tot = summary.totals
    t.add_row("total", str(tot.received), str(tot.written), str(tot.rejected), str(tot.gaps), str(tot.missing))
    console.print(t)
    files = ", ".join(str(f) for f in summary.files)
    console.print(f"{len(summary.files)} file(s), {summary.bytes_on_disk / 2**20:.2f} MiB: {files}", highlight=False)
    if summary.db:
        console.print(f"{summary.passes} pass(es), {summary.cells} map cells into {summary.db}", highlight=False)
    if summary.db_error:
        console.print(f"[red]{summary.db_error}[/red]", highlight=False)
