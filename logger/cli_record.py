"""``tlog record``, ``tlog node recorder``, ``tlog info`` and ``tlog recover``."""

from __future__ import annotations

import contextlib
import json
import re
import signal
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, Any, Optional

import typer
from rich.console import Console
from rich.table import Table

from logger.cli import _default_dial, _load, _parse_fault, _with_control, app, node_app
from processing.simulator import FieldSpec, HitchSpec, SimSpec
from storage.mcap_io import META_ACCOUNTING, WriterOptions
from storage.recording import SplitPolicy

EXIT_FAILED = 1
_UNITS = {
    "": 1,
    "b": 1,
    "k": 1000,
    "kb": 1000,
    "m": 1000**2,
    "mb": 1000**2,
    "g": 1000**3,
    "gb": 1000**3,
    "t": 1000**4,
    "tb": 1000**4,
    "kib": 2**10,
    "mib": 2**20,
    "gib": 2**30,
    "tib": 2**40,
}
_SECONDS = {"": 1, "s": 1, "m": 60, "min": 60, "h": 3600}


def parse_size(text: str) -> int:
    """'1GiB', '500MB', '1048576' -> bytes."""
    m = re.fullmatch(r"\s*([0-9]*\.?[0-9]+)\s*([a-zA-Z]*)\s*", text)
    if not m or m.group(2).lower() not in _UNITS:
        raise typer.BadParameter(f"{text!r}: a size such as 500MB, 1GiB or 1048576 (bytes)")
    return int(float(m.group(1)) * _UNITS[m.group(2).lower()])


def parse_duration(text: str) -> float:
    """'10m', '1h', '90s', '90' -> seconds."""
    m = re.fullmatch(r"\s*([0-9]*\.?[0-9]+)\s*([a-z]*)\s*", text)
    if not m or m.group(2) not in _SECONDS:
        raise typer.BadParameter(f"{text!r}: a duration such as 90, 90s, 10m or 1h")
    return float(m.group(1)) * _SECONDS[m.group(2)]


#: the summary-database options of `tlog record` and `tlog node recorder` (and the cell length of `tlog reindex`)
RecordDbOption = Annotated[
    Optional[str], typer.Option("--db", help="Summary database: a path or SQLAlchemy URL (default: OUT/tlog.sqlite).")
]
SummaryOption = Annotated[
    bool, typer.Option("--summary/--no-summary", help="Write each pass's summary and map cells to the database.")
]
CellMOption = Annotated[float, typer.Option("--cell-m", help="Map cell length along a pass, m.", min=0.5)]


def _signals(stop: threading.Event) -> Callable[[], None]:
    """SIGTERM and Ctrl-C set ``stop``; returns the restorer."""
    old_term = signal.signal(signal.SIGTERM, lambda *_: stop.set())
    old_int = signal.signal(signal.SIGINT, lambda *_: stop.set())

    def restore() -> None:
        signal.signal(signal.SIGTERM, old_term)
        signal.signal(signal.SIGINT, old_int)

    return restore


def _record_options(
    out: Path,
    split_size: str | None,
    split_duration: str | None,
    min_free: str,
    flush_interval: float,
    fsync: bool,
    field: str,
    operator: str,
    db: str | None = None,
    summary: bool = True,
    cell_m: float = 5.0,
) -> Any:
    """The recording options of `tlog record` and `tlog node recorder` from their flags."""
    from logger.record import RecordOptions
    from storage.summary_db import DEFAULT_DB_NAME

    return RecordOptions(
        out,
        SplitPolicy(
            parse_size(split_size) if split_size else 0,
            int(parse_duration(split_duration) * 1e9) if split_duration else 0,
        ),
        parse_size(min_free),
        WriterOptions(flush_interval_ns=int(flush_interval * 1e9), fsync=fsync),
        field,
        operator,
        db=(db or str(out / DEFAULT_DB_NAME)) if summary else None,
        cell_m=cell_m,
    )


@app.command("record")
def record(
    out: Annotated[Path, typer.Option(help="Folder for the recording's files.")] = Path("recordings"),
    source: Annotated[
        Optional[list[str]],
        typer.Option(help="Where the samples come from, repeatable (sim, board, nmea, can; `tlog sources`)."),
    ] = None,
    source_option: Annotated[
        Optional[list[str]],
        typer.Option("--source-option", help="SOURCE.KEY=VALUE for a source (over its [inputs.SOURCE] table)."),
    ] = None,
    config: Annotated[Optional[Path], typer.Option(help="Tractor configuration (default: preset mf8480).")] = None,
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
    listen: Annotated[Optional[list[str]], typer.Option(help="Zenoh endpoint to listen on.")] = None,
    connect: Annotated[Optional[list[str]], typer.Option(help="Zenoh endpoint to connect to.")] = None,
    info: Annotated[bool, typer.Option(help="Print `tlog info` of the files at the end.")] = True,
    db: RecordDbOption = None,
    write_summary: SummaryOption = True,
    cell_m: CellMOption = 5.0,
) -> None:
    """Record every sample into MCAP with the operator display. The sources are
    --source, else those the configuration has [inputs.NAME] tables for; with no
    hardware configured, the simulated tractor (publishers, controller, valve
    and recorder all started here). Stops cleanly on Ctrl-C, SIGTERM, q or --duration."""
    from logger.bus import BusConfig
    from logger.clock import FollowClock
    from logger.live import LiveSim
    from logger.record import RecordSession
    from processing.simrig import UTC_EPOCH_NS

    cfg = _with_control(_load(config), mode, set_depth)
    # the sources: --source, else those the configuration has [inputs] for, else the simulated tractor
    names = source or list(cfg.inputs) or ["sim"]
    if names != ["sim"] and "sim" in names:
        typer.echo("the simulated tractor delivers every chain: it cannot be mixed with other sources", err=True)
        raise typer.Exit(2)
    faults = tuple(_parse_fault(f) for f in (fault or []))
    if hitch not in ("position", "draught", "mixed", "tlog"):
        raise typer.BadParameter(f"--hitch {hitch!r}: use tlog, position, draught or mixed", param_hint="--hitch")
    spec = SimSpec(
        seed=seed,
        field=FieldSpec(passes=passes, length_m=length),
        faults=faults,
        hitch=HitchSpec(mode=hitch, dial=_default_dial(cfg, hitch, cfg.control.set_depth_mm)),  # type: ignore[arg-type]
    )
    opts = _record_options(
        out, split_size, split_duration, min_free, flush_interval, fsync, field, operator, db, write_summary, cell_m
    )
    if names != ["sim"]:
        _record_hardware(
            cfg,
            names,
            _source_options(source_option or []),
            opts,
            duration,
            no_display,
            log_every,
            BusConfig(tuple(listen or ()), tuple(connect or ())),
            info,
        )
        return
    stop = threading.Event()
    restore = _signals(stop)
    console = Console()
    err = Console(stderr=True)
    try:
        with LiveSim(cfg, spec, speed=speed, bus_config=BusConfig(tuple(listen or ()), tuple(connect or ()))) as live:
            sim = live.source
            clock = FollowClock(UTC_EPOCH_NS, lambda: sim.sim_t_ns)
            try:
                rs = RecordSession(
                    live.sessions[0],
                    cfg,
                    live.tractor,
                    opts,
                    clock,
                    "sim",
                    {
                        "sim_seed": str(seed),
                        "sim_speed": f"{speed:g}",
                        "sim_field": f"{passes} x {length:g} m",
                        "sim_hitch": hitch,
                    },
                )
            except (RuntimeError, OSError) as exc:
                err.print(f"tlog record: {exc}")
                raise typer.Exit(EXIT_FAILED) from None
            rs.start()
            if duration is not None:
                sim.duration_ns = int(duration * 1e9)
            live.start()
            assert live.sensors is not None
            display = not no_display and console.is_terminal
            _watch(live, rs, stop, console, display, log_every, live.sensors.finished.is_set)
            live.sensors.close()
            time.sleep(0.05)  # the controller's last outputs
            summary = rs.stop()
            sensor_error = live.sensors.error
    finally:
        restore()
    _print_summary(console, summary)
    if info:
        for f in summary.files:
            _print_info(console, f)
    if summary.error or sensor_error is not None:
        err.print(f"tlog record: {summary.error or repr(sensor_error)}")
        raise typer.Exit(EXIT_FAILED)
    if summary.stop_reason:
        err.print(f"tlog record: {summary.stop_reason}")
        raise typer.Exit(EXIT_FAILED)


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
) -> None:
    """`tlog record` on real inputs: receipt times from the UTC wall clock."""
    from logger.clock import UtcClock
    from logger.hardware import HardwareLive, open_sources
    from logger.live import tractor_id
    from logger.record import RecordSession
    from logger.sources import SourceError

    try:
        sources = open_sources(cfg, names, cli_opts)
    except SourceError as exc:
        typer.echo(f"tlog record: {exc}", err=True)
        raise typer.Exit(2) from None
    stop = threading.Event()
    restore = _signals(stop)
    console = Console()
    tractor = tractor_id(cfg)
    try:
        with HardwareLive(cfg, sources, bc, tractor) as live:
            try:
                rs = RecordSession(live.sessions[0], cfg, tractor, opts, UtcClock(), "+".join(names))
            except (RuntimeError, OSError) as exc:
                typer.echo(f"tlog record: {exc}", err=True)
                raise typer.Exit(EXIT_FAILED) from None
            rs.start()
            live.start()
            t_end = time.monotonic() + duration if duration is not None else None

            def finished() -> bool:
                return live.finished() or (t_end is not None and time.monotonic() >= t_end)

            _watch(live, rs, stop, console, not no_display and console.is_terminal, log_every, finished)
            live.stop_sources()
            time.sleep(0.05)
            summary = rs.stop()
            error = live.error
    finally:
        restore()
    _print_summary(console, summary)
    if info:
        for f in summary.files:
            _print_info(console, f)
    if summary.error or error is not None or summary.stop_reason:
        typer.echo(f"tlog record: {summary.error or summary.stop_reason or repr(error)}", err=True)
        raise typer.Exit(EXIT_FAILED)


def _health(rs: Any, meter: Any, t0: float) -> Any:
    from logger.display import Health

    tot = rs.recorder.totals()
    w = rs.sink.writer
    return Health(
        meter.update(rs.recorder),
        tot.gaps,
        tot.missing,
        tot.rejected,
        w.bytes_written if w is not None else 0,
        rs.free_bytes(),
        Path(w.path).name if w is not None else "",
        time.monotonic() - t0,
    )


def _print_pass_events(console: Console, recorder: Any, printed: int) -> int:
    """Log lines for the passes the recorder started and ended since ``printed`` events; the new count."""
    from logger.display import event_line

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
) -> None:
    """Until the source ends, the recorder stops, or ``stop``: the display or log lines."""
    from logger.display import KeyReader, RateMeter, key_request, render, status_line
    from logger.nodes import put_request

    meter = RateMeter()
    t0 = time.monotonic()

    def done() -> bool:
        return stop.is_set() or finished() or rs.stopped

    if not display:
        next_log = t0 + log_every
        printed = 0
        while not done():
            time.sleep(0.1)
            printed = _print_pass_events(console, rs.recorder, printed)
            if time.monotonic() >= next_log:
                console.print(status_line(rs.recorder, _health(rs, meter, t0)), highlight=False)
                next_log += log_every
        return
    from rich.live import Live

    def on_key(k: str) -> None:
        if k in ("q", "Q"):
            stop.set()
            return
        req = key_request(k, rs.recorder)
        if req is not None:
            put_request(live.sessions[0], live.tractor, origin="display", **req)

    keys = KeyReader(on_key).start() if KeyReader.available() else None
    title = f"tlog record · {live.config.tractor.name} · {live.config.implement.name}"
    try:
        with Live(render(rs.recorder, _health(rs, meter, t0), title), console=console, refresh_per_second=4) as lv:
            while not done():
                time.sleep(0.25)
                lv.update(render(rs.recorder, _health(rs, meter, t0), title))
    finally:
        if keys is not None:
            keys.close()


def _print_summary(console: Console, summary: Any) -> None:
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


def _fmt_time(t_ns: int) -> str:
    s, ns = divmod(t_ns, 1_000_000_000)
    return time.strftime("%Y-%m-%d %H:%M:%S", time.gmtime(s)) + f".{ns // 1_000_000:03d} UTC"


def _print_info(console: Console, path: Path) -> None:
    from storage.mcap_scan import describe

    i = describe(path)
    state = "finalised" if i.finalised else f"NOT finalised ({i.problem}); `tlog recover` makes it whole"
    console.print(f"[bold]{i.path}[/bold]", highlight=False)
    console.print(
        f"  size {i.size_bytes / 2**20:.2f} MiB, {state}\n"
        f"  duration {i.duration_s:.3f} s: {_fmt_time(i.start_ns)} … {_fmt_time(i.end_ns)}\n"
        f"  messages {i.messages} in {i.chunks} chunks"
        + (f" ({i.compression})" if i.compression else "")
        + (f", written by {i.library}" if i.library else ""),
        highlight=False,
    )
    t = Table(show_edge=False, pad_edge=False)
    width = max((len(c.topic) for c in i.channels), default=7)
    # the key expression is never cut: it is what a user greps for
    t.add_column("channel", no_wrap=True, min_width=width)
    t.add_column("schema", no_wrap=True)  # tlog.v1.* shown without the package
    for col in ("msgs", "Hz", "gaps", "rejected"):
        t.add_column(col, justify="right")
    for c in i.channels:
        t.add_row(
            c.topic,
            c.schema.removeprefix("tlog.v1."),
            str(c.messages),
            f"{c.rate_hz:.1f}",
            "?" if c.gaps is None else str(c.gaps),
            "?" if c.rejected is None else str(c.rejected),
        )
    console.print(t)
    for name, values in i.metadata.items():
        if name == META_ACCOUNTING:
            continue
        shown = {k: v for k, v in values.items() if v}
        console.print(f"  metadata {name}: " + ", ".join(f"{k}={v}" for k, v in shown.items()), highlight=False)
    for name, media, size in i.attachments:
        console.print(f"  attachment {name} ({media}, {size} bytes)", highlight=False)


def info_json(path: Path) -> dict[str, Any]:
    import dataclasses

    from storage.mcap_scan import describe

    i = describe(path)
    d = dataclasses.asdict(i)
    d["duration_s"] = i.duration_s
    return d


@app.command("info")
def info_cmd(
    files: Annotated[list[Path], typer.Argument(help="MCAP files.")],
    fmt: Annotated[str, typer.Option("--format", help="text or json")] = "text",
) -> None:
    """Like `ros2 bag info`: duration, start/end, channels with message counts,
    rates and schemas, gaps, metadata, and whether each file was finalised."""
    from storage.mcap_scan import NotMcapError

    console = Console()
    bad = 0
    out = []
    for f in files:
        try:
            if fmt == "json":
                out.append(info_json(f))
            else:
                _print_info(console, f)
        except (NotMcapError, OSError) as exc:
            typer.echo(f"{f}: {exc}", err=True)
            bad += 1
    if fmt == "json":
        typer.echo(json.dumps(out, indent=1, default=str))
    if bad:
        raise typer.Exit(EXIT_FAILED)


@app.command("recover")
def recover_cmd(
    file: Annotated[Path, typer.Argument(help="A recording cut off mid-write.")],
    out: Annotated[Optional[Path], typer.Option(help="Where to write (default: <file>.recovered.mcap).")] = None,
) -> None:
    """Turn a file cut off mid-write into a complete one with everything before
    the damage; say how much it kept and what it could not. The original is
    never changed."""
    from storage.mcap_scan import NotMcapError, recover

    dst = out or file.with_name(file.stem + ".recovered.mcap")
    if dst.resolve() == file.resolve():
        typer.echo("--out must differ from the file recovered", err=True)
        raise typer.Exit(2)
    try:
        res = recover(file, dst)
    except (NotMcapError, OSError) as exc:
        typer.echo(f"{file}: {exc}", err=True)
        raise typer.Exit(EXIT_FAILED) from None
    rep = res.source
    typer.echo(f"recovered {file} -> {dst}")
    typer.echo(
        f"  kept {res.kept_messages} messages from {rep.chunks} complete chunks, "
        f"{len(rep.channels)} channels, {len(rep.attachments)} attachments, {len(rep.metadata)} metadata records"
    )
    if rep.finalised and not rep.damaged_chunks:
        typer.echo("  the file was finalised already: nothing was lost")
    else:
        typer.echo(f"  lost: {rep.lost_bytes} bytes at the end ({rep.stopped or 'none'})")
    for d in rep.damaged_chunks:
        typer.echo(f"  skipped damaged {d}")
    if res.skipped_messages:
        typer.echo(f"  {res.skipped_messages} messages on channels the file never declared were not kept")


@node_app.command("recorder")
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
) -> None:
    """The recorder alone: records tlog/<tractor>/** from the bus until SIGTERM,
    Ctrl-C or --duration, with receipt times from the UTC wall clock."""
    from logger.bus import BusConfig, open_session
    from logger.clock import UtcClock
    from logger.record import RecordSession

    cfg = _load(config)
    opts = _record_options(
        out, split_size, split_duration, min_free, flush_interval, fsync, field, operator, db, write_summary, cell_m
    )
    stop = threading.Event()
    restore = _signals(stop)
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
    console = Console()
    _print_summary(console, summary)
    if summary.stop_reason or summary.error:
        typer.echo(f"tlog node recorder: {summary.stop_reason or summary.error}", err=True)
        raise typer.Exit(EXIT_FAILED)


__all__ = ["parse_duration", "parse_size"]
